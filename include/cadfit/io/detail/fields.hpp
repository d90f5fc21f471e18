#pragma once
/// \file
/// The point-field names the readers understand (PLY vertex properties, XYZ/CSV header columns),
/// mapped to the slot they fill. Internal.

#include <string_view>

namespace cadfit::detail::io {

/// The slot a field name fills: 0..2 = x y z, 3..5 = nx ny nz (or normal_x normal_y normal_z),
/// -1 = a field cadfit skips. Exact, case-sensitive match (callers fold case first if their
/// format is case-insensitive).
inline int point_field_slot(std::string_view n) {
  if (n == "x") return 0;
  if (n == "y") return 1;
  if (n == "z") return 2;
  if (n == "nx" || n == "normal_x") return 3;
  if (n == "ny" || n == "normal_y") return 4;
  if (n == "nz" || n == "normal_z") return 5;
  return -1;
}

}  // namespace cadfit::detail::io
