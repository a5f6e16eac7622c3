#include "fcmnet/train/checkpoint.h"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "fcmnet/core/io.h"

namespace fcmnet::train {

namespace {
constexpr char kMagic[8] = {'F', 'C', 'M', 'N', 'C', 'K', 'P', 'T'};
constexpr uint32_t kVersion = 1;

template <typename T>
void putRaw(std::string& s, T x) {
  s.append(reinterpret_cast<const char*>(&x), sizeof(T));
}

class Reader {
 public:
  Reader(const std::string& b, const std::string& src) : b_(b), src_(src) {}
  template <typename T>
  T get(const char* what) {
    need(sizeof(T), what);
    T x;
    std::memcpy(&x, b_.data() + off_, sizeof(T));
    off_ += sizeof(T);
    return x;
  }
  std::string bytes(size_t n, const char* what) {
    need(n, what);
    std::string s = b_.substr(off_, n);
    off_ += n;
    return s;
  }
  size_t offset() const { return off_; }

 private:
  void need(size_t n, const char* what) {
    if (n > b_.size() - 4 - off_ || off_ + n > b_.size() - 4)
      throw CheckpointError(src_ + ": blob table runs past the end of the data (" + what + ")");
  }
  const std::string& b_;
  const std::string& src_;
  size_t off_ = 0;
};
}  // namespace

void Checkpoint::put(const std::string& name, std::string bytes) {
  if (name.empty() || name.size() > 255)
    throw std::invalid_argument("Checkpoint::put: blob name must be 1..255 bytes");
  if (!blobs_.count(name)) order_.push_back(name);
  blobs_[name] = std::move(bytes);
}

const std::string& Checkpoint::get(const std::string& name) const {
  auto it = blobs_.find(name);
  if (it == blobs_.end()) {
    std::string list;
    for (const auto& n : order_) list += (list.empty() ? "" : ", ") + n;
    throw CheckpointError("checkpoint has no blob '" + name + "' (it has: " + list + ")");
  }
  return it->second;
}

std::vector<std::string> Checkpoint::names() const {
  return order_;
}

void Checkpoint::putInt(const std::string& name, int64_t v) {
  std::string s;
  putRaw(s, v);
  put(name, s);
}
int64_t Checkpoint::getInt(const std::string& name) const {
  const std::string& s = get(name);
  if (s.size() != 8)
    throw CheckpointError("checkpoint blob '" + name + "' is " + std::to_string(s.size()) +
                          " bytes, expected an 8-byte integer");
  int64_t v;
  std::memcpy(&v, s.data(), 8);
  return v;
}
void Checkpoint::putReal(const std::string& name, double v) {
  std::string s;
  putRaw(s, v);
  put(name, s);
}
double Checkpoint::getReal(const std::string& name) const {
  const std::string& s = get(name);
  if (s.size() != 8)
    throw CheckpointError("checkpoint blob '" + name + "' is " + std::to_string(s.size()) +
                          " bytes, expected an 8-byte real");
  double v;
  std::memcpy(&v, s.data(), 8);
  return v;
}

std::string Checkpoint::serialize() const {
  std::string out(kMagic, sizeof(kMagic));
  putRaw<uint32_t>(out, kVersion);
  putRaw<uint32_t>(out, static_cast<uint32_t>(order_.size()));
  const size_t size_at = out.size();
  putRaw<uint64_t>(out, 0);  // total size, patched below
  for (const auto& n : order_) {
    const std::string& d = blobs_.at(n);
    putRaw<uint32_t>(out, static_cast<uint32_t>(n.size()));
    out += n;
    putRaw<uint64_t>(out, d.size());
    putRaw<uint32_t>(out, crc32(d.data(), d.size()));
  }
  for (const auto& n : order_) out += blobs_.at(n);
  const uint64_t total = out.size() + 4;
  std::memcpy(&out[size_at], &total, 8);
  putRaw<uint32_t>(out, crc32(out.data(), out.size()));
  return out;
}

Checkpoint Checkpoint::parse(const std::string& b, const std::string& src) {
  const size_t head = sizeof(kMagic) + 4 + 4 + 8;
  if (b.size() < head + 4)
    throw CheckpointError(src + ": truncated: " + std::to_string(b.size()) +
                          " bytes, shorter than a checkpoint header");
  if (std::memcmp(b.data(), kMagic, sizeof(kMagic)) != 0)
    throw CheckpointError(src + ": not an fcmnet checkpoint (bad magic)");
  uint32_t version, count;
  uint64_t total;
  std::memcpy(&version, b.data() + 8, 4);
  std::memcpy(&count, b.data() + 12, 4);
  std::memcpy(&total, b.data() + 16, 8);
  if (version != kVersion)
    throw CheckpointError(src + ": checkpoint version " + std::to_string(version) +
                          ", this build reads version " + std::to_string(kVersion));
  if (total != b.size())
    throw CheckpointError(
        src + ": " + (b.size() < total ? std::string("truncated") : std::string("too long")) +
        ": file has " + std::to_string(b.size()) + " bytes, header says " + std::to_string(total));
  uint32_t file_crc;
  std::memcpy(&file_crc, b.data() + b.size() - 4, 4);
  const uint32_t actual = crc32(b.data(), b.size() - 4);
  if (file_crc != actual)
    throw CheckpointError(src + ": file CRC mismatch (corrupted): stored " +
                          std::to_string(file_crc) + ", computed " + std::to_string(actual));
  Reader r(b, src);
  r.bytes(head, "header");
  struct Entry {
    std::string name;
    uint64_t size;
    uint32_t crc;
  };
  std::vector<Entry> table;
  for (uint32_t i = 0; i < count; ++i) {
    const uint32_t len = r.get<uint32_t>("name length");
    if (len == 0 || len > 255)
      throw CheckpointError(src + ": blob " + std::to_string(i) + " has a bad name length " +
                            std::to_string(len));
    Entry e;
    e.name = r.bytes(len, "name");
    e.size = r.get<uint64_t>("data size");
    e.crc = r.get<uint32_t>("data CRC");
    table.push_back(std::move(e));
  }
  Checkpoint c;
  for (const auto& e : table) {
    if (e.size > b.size()) throw CheckpointError(src + ": blob '" + e.name + "' too large");
    std::string d = r.bytes(e.size, e.name.c_str());
    if (crc32(d.data(), d.size()) != e.crc)
      throw CheckpointError(src + ": blob '" + e.name + "' CRC mismatch (corrupted)");
    if (c.has(e.name)) throw CheckpointError(src + ": duplicate blob '" + e.name + "'");
    c.put(e.name, std::move(d));
  }
  if (r.offset() != b.size() - 4)
    throw CheckpointError(src + ": " + std::to_string(b.size() - 4 - r.offset()) +
                          " unexplained bytes after the blobs");
  return c;
}

void Checkpoint::save(const std::string& path) const {
  writeFileAtomic(path, serialize());
}

Checkpoint Checkpoint::load(const std::string& path) {
  std::string bytes;
  try {
    bytes = readFile(path);
  } catch (const std::exception& e) {
    throw CheckpointError(e.what());
  }
  return parse(bytes, path);
}

CheckpointDir::CheckpointDir(std::string dir, int keep) : dir_(std::move(dir)), keep_(keep) {
  if (keep_ < 1) keep_ = 1;
  std::error_code ec;
  std::filesystem::create_directories(dir_, ec);
  if (ec || !std::filesystem::is_directory(dir_))
    throw std::runtime_error("cannot create checkpoint directory '" + dir_ + "': " + ec.message());
  // A kill during save() leaves ckpt_*.bin.tmp.<pid> / latest.tmp.<pid> (writeFileAtomic).
  removed_ = removeStaleTemporaries(dir_);
}

namespace {
/// The update index of a checkpoint file name, exactly as fileName() writes it (ckpt_%06lld.bin),
/// or -1: temporaries (ckpt_*.bin.tmp.<pid>), other names and absurd indices are no checkpoint.
int64_t updateOfName(const std::string& name) {
  if (name.size() < 10 || name.size() > 28 || name.compare(0, 5, "ckpt_") != 0 ||
      name.compare(name.size() - 4, 4, ".bin") != 0)
    return -1;
  const std::string digits = name.substr(5, name.size() - 9);
  if (digits.empty() || digits.size() > 18 ||
      digits.find_first_not_of("0123456789") != std::string::npos)
    return -1;
  const int64_t u = std::stoll(digits);
  return CheckpointDir::fileName(u) == name ? u : -1;
}
}  // namespace

std::string CheckpointDir::fileName(int64_t update) {
  char buf[48];
  std::snprintf(buf, sizeof(buf), "ckpt_%06lld.bin", static_cast<long long>(update));
  return buf;
}

std::vector<int64_t> CheckpointDir::list() const {
  std::vector<int64_t> out;
  for (const auto& entry : std::filesystem::directory_iterator(dir_)) {
    std::error_code ec;
    if (!entry.is_regular_file(ec)) continue;
    const int64_t u = updateOfName(entry.path().filename().string());
    if (u >= 0) out.push_back(u);
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::string CheckpointDir::save(const Checkpoint& ckpt, int64_t update) {
  const std::string name = fileName(update);
  const std::string path = dir_ + "/" + name;
  ckpt.save(path);
  writeFileAtomic(dir_ + "/latest", name + "\n");
  std::vector<int64_t> all = list();
  // Keep the newest `keep_` (and always the one just written).
  const int excess = static_cast<int>(all.size()) - keep_;
  for (int i = 0; i < excess; ++i) {
    if (all[i] == update) continue;
    std::error_code ec;
    std::filesystem::remove(dir_ + "/" + fileName(all[i]), ec);
  }
  return path;
}

std::optional<CheckpointDir::Loaded> CheckpointDir::loadLatest(
    std::vector<std::string>* warnings) const {
  auto warn = [&](const std::string& w) {
    if (warnings) warnings->push_back(w);
  };
  std::vector<int64_t> candidates;
  // The pointer first.
  try {
    std::string s = readFile(dir_ + "/latest", 4096);
    while (!s.empty() && (s.back() == '\n' || s.back() == '\r' || s.back() == ' ')) s.pop_back();
    const int64_t u = updateOfName(s);
    if (u >= 0)
      candidates.push_back(u);
    else
      warn(dir_ + "/latest: malformed pointer '" + s + "', scanning the directory");
  } catch (const std::exception&) {
    // No pointer: fall through to scanning (e.g. a crash before the first pointer write).
  }
  std::vector<int64_t> all = list();
  for (auto it = all.rbegin(); it != all.rend(); ++it)
    if (std::find(candidates.begin(), candidates.end(), *it) == candidates.end())
      candidates.push_back(*it);
  for (int64_t u : candidates) {
    const std::string path = dir_ + "/" + fileName(u);
    if (!std::filesystem::exists(path)) {
      warn(path + ": named by 'latest' but missing");
      continue;
    }
    try {
      Loaded l{Checkpoint::load(path), path, u};
      return l;
    } catch (const std::exception& e) {
      warn(std::string(e.what()) + "; trying an older checkpoint");
    }
  }
  return std::nullopt;
}

}  // namespace fcmnet::train
