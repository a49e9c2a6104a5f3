#pragma once
// File names made from names the user or a device chose (device ids, sensor names): letters,
// digits, '-' and '.' stay, anything else becomes '_', so the result is one path component
// that needs no quoting in a shell ("00:06:66:00:3A:1F" -> "00_06_66_00_3A_1F").
#include <cctype>
#include <string>
#include <string_view>

namespace shimmercal {

inline std::string file_safe(std::string_view s) {
  std::string out;
  for (const char c : s) out += (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '.') ? c : '_';
  // "." and ".." are no file names; a leading dot would hide the file.
  if (!out.empty() && out.front() == '.') out.front() = '_';
  return out;
}

}  // namespace shimmercal
