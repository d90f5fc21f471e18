#pragma once
/// \file
/// LZF (Marc Lehmann's liblzf stream format, used by PCD `binary_compressed`), written from
/// the format description: a stream of chunks, each starting with a control byte c.
///  * c < 32: a literal run of c + 1 bytes follows.
///  * otherwise a back reference: len = c >> 5 (if 7, a further byte is added), then a byte
///    b; the match starts ((c & 31) << 8) + b + 1 bytes back and is len + 2 bytes long.

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

namespace cadfit::detail::io {

/// Decompresses `in[0, in_size)` into exactly `out_size` bytes at `out`. Returns false when the
/// stream is malformed (a reference before the start, a run past either end, or a stream that
/// ends before `out_size` bytes). Never reads or writes outside the two buffers. O(out_size).
inline bool lzf_decompress(const unsigned char* in, std::size_t in_size, unsigned char* out,
                           std::size_t out_size) noexcept {
  std::size_t ip = 0, op = 0;
  while (ip < in_size) {
    const unsigned c = in[ip++];
    if (c < 32) {
      const std::size_t len = c + 1;
      if (in_size - ip < len || out_size - op < len) return false;
      std::memcpy(out + op, in + ip, len);
      ip += len;
      op += len;
    } else {
      std::size_t len = c >> 5;
      if (len == 7) {
        if (ip >= in_size) return false;
        len += in[ip++];
      }
      if (ip >= in_size) return false;
      const std::size_t back = ((static_cast<std::size_t>(c & 31u)) << 8) + in[ip++] + 1;
      len += 2;
      if (back > op || out_size - op < len) return false;
      const unsigned char* ref = out + op - back;
      for (std::size_t k = 0; k < len; ++k) out[op + k] = ref[k];  // may overlap: byte by byte
      op += len;
    }
  }
  return op == out_size;
}

/// Compresses `in` into an LZF stream (greedy, 3-byte hash, 8 KiB window). The result is at
/// most in.size() + in.size() / 32 + 1 bytes. O(n).
inline std::string lzf_compress(const unsigned char* in, std::size_t n) {
  std::string out;
  out.reserve(n + n / 32 + 16);
  constexpr std::size_t hash_bits = 14;
  std::vector<std::size_t> table(std::size_t{1} << hash_bits, static_cast<std::size_t>(-1));
  std::size_t lit_start = 0;  // first byte of the pending literal run
  auto flush_literals = [&](std::size_t upto) {
    while (lit_start < upto) {
      const std::size_t len = std::min<std::size_t>(32, upto - lit_start);
      out += static_cast<char>(len - 1);
      out.append(reinterpret_cast<const char*>(in + lit_start), len);
      lit_start += len;
    }
  };
  std::size_t ip = 0;
  while (ip + 2 < n) {
    const std::uint32_t v =
        (std::uint32_t{in[ip]} << 16) | (std::uint32_t{in[ip + 1]} << 8) | in[ip + 2];
    const std::size_t h =
        ((v * 2654435761u) >> (32 - hash_bits)) & ((std::size_t{1} << hash_bits) - 1);
    const std::size_t ref = table[h];
    table[h] = ip;
    if (ref != static_cast<std::size_t>(-1) && ip - ref - 1 < 8192 && in[ref] == in[ip] &&
        in[ref + 1] == in[ip + 1] && in[ref + 2] == in[ip + 2]) {
      std::size_t len = 3;
      const std::size_t max_len = std::min<std::size_t>(264, n - ip);
      while (len < max_len && in[ref + len] == in[ip + len]) ++len;
      flush_literals(ip);
      const std::size_t off = ip - ref - 1;
      const std::size_t l = len - 2;
      if (l < 7) {
        out += static_cast<char>((l << 5) | (off >> 8));
      } else {
        out += static_cast<char>((7u << 5) | (off >> 8));
        out += static_cast<char>(l - 7);
      }
      out += static_cast<char>(off & 0xffu);
      ip += len;
      lit_start = ip;
    } else {
      ++ip;
    }
  }
  flush_literals(n);
  return out;
}

}  // namespace cadfit::detail::io
