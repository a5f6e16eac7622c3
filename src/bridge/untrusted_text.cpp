#include "fcmnet/bridge/untrusted_text.h"

namespace fcmnet::bridge {

std::string clipUntrusted(const std::string& s, size_t max_chars) {
  const bool cut = s.size() > max_chars;
  std::string out = cut ? s.substr(0, max_chars) : s;
  for (char& ch : out)
    if (static_cast<unsigned char>(ch) < 0x20 || ch == 0x7f) ch = '?';
  if (cut) out += "... (" + std::to_string(s.size()) + " bytes)";
  return out;
}

}  // namespace fcmnet::bridge
