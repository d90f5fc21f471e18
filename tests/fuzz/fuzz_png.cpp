// libFuzzer target: the PNG decoder (libpng behind cadfit's setjmp guard, header size caps).
#include <cstddef>
#include <cstdint>

#include "cadfit/image/png.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    (void)cadfit::decode_png(data, size, "fuzz.png");
  } catch (const cadfit::Error&) {
  }
  return 0;
}
