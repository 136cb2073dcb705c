// A JSON string literal for hand-written JSON lines (aloftd's call log,
// aloft-load's results): quotes, backslashes and control characters escaped.
#pragma once

#include <string>
#include <string_view>

#include "absl/strings/str_format.h"

namespace aloft {

inline std::string JsonString(std::string_view s) {
  std::string out = "\"";
  for (const char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          out += absl::StrFormat("\\u%04x", c);
        } else {
          out += c;
        }
    }
  }
  return out + "\"";
}

}  // namespace aloft
