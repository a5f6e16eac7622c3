#pragma once
/// @file io.h
/// Small I/O helpers shared by weight files, checkpoints and metrics: CRC-32 and atomic writes.

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace fcmnet {

/// CRC-32 (IEEE 802.3, reflected, polynomial 0xEDB88320; the zlib/PNG one). `crc` chains calls:
/// crc32(b, nb, crc32(a, na)) == crc32(a ++ b).
uint32_t crc32(const void* data, size_t size, uint32_t crc = 0);

/// Writes `size` bytes to `path` atomically: a temporary file in the same directory
/// (`path.tmp.<pid>`), fsync, rename over `path`, fsync of the directory. Either the old or the new
/// content is there after a crash; a process killed mid-write leaves its temporary behind (see
/// removeStaleTemporaries). @throw std::runtime_error naming the path and the failing call.
void writeFileAtomic(const std::string& path, const void* data, size_t size);
inline void writeFileAtomic(const std::string& path, const std::string& content) {
  writeFileAtomic(path, content.data(), content.size());
}

/// Removes what writeFileAtomic leaves behind when its process is killed mid-write: the files
/// `<name>.tmp.<digits>` directly in `dir` whose writer, the process with that pid, is no longer
/// running, or is this process (called at start-up, before this process writes there; a restarted
/// process in a container often gets its predecessor's pid). A temporary of another running
/// process is kept: it may be writing it. Returns the names of the removed files, sorted. Never
/// throws: a missing directory or a file that cannot be removed is skipped.
std::vector<std::string> removeStaleTemporaries(const std::string& dir);

/// Reads a whole file. @throw std::runtime_error naming the path when it cannot be read or is
/// larger than `max_bytes`.
std::string readFile(const std::string& path, size_t max_bytes = size_t(1) << 32);

}  // namespace fcmnet
