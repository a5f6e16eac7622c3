#pragma once
/// @file io.h
/// Small I/O helpers shared by weight files, checkpoints and metrics: CRC-32 and atomic writes.

#include <cstddef>
#include <cstdint>
#include <string>

namespace fcmnet {

/// CRC-32 (IEEE 802.3, reflected, polynomial 0xEDB88320; the zlib/PNG one). `crc` chains calls:
/// crc32(b, nb, crc32(a, na)) == crc32(a ++ b).
uint32_t crc32(const void* data, size_t size, uint32_t crc = 0);

/// Writes `size` bytes to `path` atomically: a temporary file in the same directory, fsync, rename
/// over `path`, fsync of the directory. Either the old or the new content is there after a crash.
/// @throw std::runtime_error naming the path and the failing call.
void writeFileAtomic(const std::string& path, const void* data, size_t size);
inline void writeFileAtomic(const std::string& path, const std::string& content) {
  writeFileAtomic(path, content.data(), content.size());
}

/// Reads a whole file. @throw std::runtime_error naming the path when it cannot be read or is
/// larger than `max_bytes`.
std::string readFile(const std::string& path, size_t max_bytes = size_t(1) << 32);

}  // namespace fcmnet
