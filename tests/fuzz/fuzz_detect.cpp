// libFuzzer target: the dispatcher (content sniffing) followed by the chosen parser.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "cadfit/io/io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  try {
    const cadfit::FileFormat f = cadfit::detect_format("fuzz.bin", bytes);
    (void)cadfit::parse_file<float>(bytes, f, "fuzz.bin");
  } catch (const cadfit::Error&) {
  }
  return 0;
}
