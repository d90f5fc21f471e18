// libFuzzer target: cadfit::parse_ply on arbitrary bytes, float and double. A cadfit::Error is
// the expected answer to bad input; anything else (a crash, a sanitizer report, a foreign
// exception escaping) is a finding.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "cadfit/io/io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  try {
    (void)cadfit::parse_ply<float>(bytes, "fuzz.ply");
  } catch (const cadfit::Error&) {
  }
  try {
    (void)cadfit::parse_ply<double>(bytes, "fuzz.ply");
  } catch (const cadfit::Error&) {
  }
  return 0;
}
