#pragma once
/// @file untrusted_text.h
/// Strings that come from messages (a worker id, a publisher's caller id, an error quoting a
/// received weight file or options text) are untrusted: any length, any bytes. What the nodes log
/// or republish of them goes through clipUntrusted, so that a 120 MB worker id is a short log line.

#include <cstddef>
#include <string>

namespace fcmnet::bridge {

/// Characters of an untrusted name (worker id, caller id) kept in a log line or status field.
constexpr size_t kMaxUntrustedChars = 64;
/// Characters kept of an error message that may quote untrusted text.
constexpr size_t kMaxUntrustedErrorChars = 512;

/// `s` with control characters (bytes < 0x20 and 0x7f: forged log lines, terminal escapes) shown
/// as '?', and, when longer than `max_chars` bytes, cut to its first `max_chars` bytes followed by
/// "... (N bytes)", N the full length.
std::string clipUntrusted(const std::string& s, size_t max_chars = kMaxUntrustedChars);

}  // namespace fcmnet::bridge
