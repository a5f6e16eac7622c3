#include "fcmnet/core/team_auth.h"

#include <fcntl.h>
#include <sodium.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <mutex>

namespace fcmnet {

static_assert(kTeamKeyBytes == crypto_auth_KEYBYTES, "team key size");
static_assert(kAuthTagBytes == crypto_auth_BYTES, "tag size");

namespace {
std::string sysError(const std::string& what, const std::string& path, int err) {
  return "team key file '" + path + "': " + what + ": " + std::strerror(err);
}
}  // namespace

void initSodium() {
  static std::once_flag once;
  static int rc = 0;
  std::call_once(once, [] { rc = sodium_init(); });  // 0: started, 1: already started
  if (rc < 0) throw TeamAuthError("libsodium failed to initialise (sodium_init)");
}

TeamKey::TeamKey() {
  bytes_.fill(0);
}
TeamKey::TeamKey(const std::array<uint8_t, kTeamKeyBytes>& bytes) : bytes_(bytes) {}
TeamKey::TeamKey(const TeamKey& o) : bytes_(o.bytes_) {}
TeamKey& TeamKey::operator=(const TeamKey& o) {
  bytes_ = o.bytes_;
  return *this;
}
TeamKey::~TeamKey() {
  sodium_memzero(bytes_.data(), bytes_.size());
}

TeamKey randomTeamKey() {
  initSodium();
  std::array<uint8_t, kTeamKeyBytes> b;
  crypto_auth_keygen(b.data());
  TeamKey k(b);
  sodium_memzero(b.data(), b.size());
  return k;
}

TeamKey loadTeamKey(const std::string& path) {
  initSodium();
  if (path.empty()) throw TeamAuthError("team key file: no path given");
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
  if (fd < 0) {
    const int err = errno;
    throw TeamAuthError(sysError(
        err == ELOOP ? "cannot open (a symbolic link is not accepted)" : "cannot open", path, err));
  }
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  struct stat st;
  if (::fstat(fd, &st) != 0) throw TeamAuthError(sysError("cannot stat", path, errno));
  if (!S_ISREG(st.st_mode)) throw TeamAuthError("team key file '" + path + "': not a regular file");
  if (st.st_mode & (S_IRWXG | S_IRWXO)) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
    throw TeamAuthError("team key file '" + path + "': mode " + mode +
                        " gives the group or others access; the key must be readable by its "
                        "owner only (chmod 600 '" +
                        path + "')");
  }
  if (st.st_size != static_cast<off_t>(kTeamKeyBytes))
    throw TeamAuthError("team key file '" + path + "': " + std::to_string(st.st_size) +
                        " bytes, a team key is exactly " + std::to_string(kTeamKeyBytes) +
                        " raw bytes (make one with `fcmnet keygen --out FILE`)");
  std::array<uint8_t, kTeamKeyBytes> b;
  size_t got = 0;
  while (got < b.size()) {
    const ssize_t r = ::read(fd, b.data() + got, b.size() - got);
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) throw TeamAuthError(sysError("cannot read", path, errno));
    if (r == 0) break;
    got += static_cast<size_t>(r);
  }
  if (got != b.size())
    throw TeamAuthError("team key file '" + path + "': short read (" + std::to_string(got) +
                        " of " + std::to_string(kTeamKeyBytes) + " bytes)");
  TeamKey k(b);
  sodium_memzero(b.data(), b.size());
  return k;
}

TeamKey makeTeamKey(const std::string& path) {
  TeamKey k = randomTeamKey();
  if (path.empty()) throw TeamAuthError("team key file: no path given");
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC | O_NOFOLLOW, 0600);
  if (fd < 0) {
    const int err = errno;
    throw TeamAuthError(sysError(err == EEXIST ? "cannot create (it exists; a key file is never "
                                                 "overwritten)"
                                               : "cannot create",
                                 path, err));
  }
  bool ok = ::fchmod(fd, 0600) == 0;  // whatever the umask
  size_t put = 0;
  while (ok && put < kTeamKeyBytes) {
    const ssize_t w = ::write(fd, k.data() + put, kTeamKeyBytes - put);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      ok = false;
      break;
    }
    put += static_cast<size_t>(w);
  }
  const int err = errno;
  ok = (::fsync(fd) == 0) && ok;
  ::close(fd);
  if (!ok) {
    ::unlink(path.c_str());
    throw TeamAuthError(sysError("cannot write", path, err));
  }
  return k;
}

TeamKey loadOrMakeTeamKey(const std::string& path, bool* made) {
  if (made) *made = false;
  if (path.empty()) throw TeamAuthError("team key file: no path given");
  struct stat st;
  if (::lstat(path.c_str(), &st) == 0 || errno != ENOENT) return loadTeamKey(path);
  // A key of our own in a temporary file beside it, then link()ed into place: link never replaces
  // an existing file, so when several nodes start at once one key wins and everybody reads it.
  const size_t slash = path.find_last_of('/');
  if (slash != std::string::npos && slash > 0)  // e.g. a fresh $ROS_HOME
    ::mkdir(path.substr(0, slash).c_str(), 0700);
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  ::unlink(tmp.c_str());  // a leftover of a killed process of the same pid
  makeTeamKey(tmp);
  const int rc = ::link(tmp.c_str(), path.c_str());
  const int err = errno;
  ::unlink(tmp.c_str());
  if (rc != 0 && err != EEXIST) throw TeamAuthError(sysError("cannot create", path, err));
  if (made) *made = rc == 0;
  return loadTeamKey(path);
}

AuthEncoder::AuthEncoder(const char* domain) {
  const size_t n = std::strlen(domain);
  bytes(reinterpret_cast<const uint8_t*>(domain), n);
}
AuthEncoder& AuthEncoder::u8(uint8_t v) {
  buf_.push_back(v);
  return *this;
}
AuthEncoder& AuthEncoder::u16(uint16_t v) {
  for (int b = 0; b < 2; ++b) buf_.push_back(static_cast<uint8_t>(v >> (8 * b)));
  return *this;
}
AuthEncoder& AuthEncoder::u32(uint32_t v) {
  for (int b = 0; b < 4; ++b) buf_.push_back(static_cast<uint8_t>(v >> (8 * b)));
  return *this;
}
AuthEncoder& AuthEncoder::u64(uint64_t v) {
  for (int b = 0; b < 8; ++b) buf_.push_back(static_cast<uint8_t>(v >> (8 * b)));
  return *this;
}
AuthEncoder& AuthEncoder::floats(const float* v, size_t n) {
  u32(static_cast<uint32_t>(n));
  for (size_t k = 0; k < n; ++k) {
    uint32_t bits;
    std::memcpy(&bits, &v[k], sizeof bits);
    u32(bits);
  }
  return *this;
}
AuthEncoder& AuthEncoder::bytes(const uint8_t* v, size_t n) {
  u32(static_cast<uint32_t>(n));
  buf_.insert(buf_.end(), v, v + n);
  return *this;
}

AuthTag authTag(const TeamKey& key, const std::vector<uint8_t>& encoded) {
  initSodium();
  AuthTag tag;
  crypto_auth(tag.data(), encoded.data(), encoded.size(), key.data());
  return tag;
}

bool authVerify(const TeamKey& key, const std::vector<uint8_t>& encoded, const uint8_t* tag,
                size_t tag_len) {
  initSodium();
  if (tag == nullptr || tag_len != kAuthTagBytes) return false;
  return crypto_auth_verify(tag, encoded.data(), encoded.size(), key.data()) == 0;
}

namespace {
/// The run identity every robot-side tag starts with (after the domain): the run nonce and the
/// team namespace (docs/security.md, "Runs").
AuthEncoder runEncoder(const char* domain, uint64_t run_nonce, const std::string& team_namespace) {
  AuthEncoder e(domain);
  e.u64(run_nonce).bytes(reinterpret_cast<const uint8_t*>(team_namespace.data()),
                         team_namespace.size());
  return e;
}
}  // namespace

std::vector<uint8_t> encodeChainMessage(const ChainMessage& m, const std::string& team_namespace) {
  AuthEncoder e = runEncoder("fcmnet/ChannelMessage/2", m.run_nonce, team_namespace);
  e.u64(m.episode).u32(m.step).u8(m.channel).u16(m.sender).u16(m.receiver).u8(m.position);
  e.floats(m.payload.h.data(), m.payload.h.size());
  e.floats(m.payload.c.data(), m.payload.c.size());
  e.bytes(m.payload.bits.data(), m.payload.bits.size());
  return e.data();
}

void tagChainMessage(const TeamKey& key, ChainMessage& msg, const std::string& team_namespace) {
  const AuthTag t = authTag(key, encodeChainMessage(msg, team_namespace));
  msg.mac.assign(t.begin(), t.end());
}

bool verifyChainMessage(const TeamKey& key, const ChainMessage& msg,
                        const std::string& team_namespace) {
  return authVerify(key, encodeChainMessage(msg, team_namespace), msg.mac.data(), msg.mac.size());
}

std::vector<uint8_t> encodeObservation(uint64_t run_nonce, const std::string& team_namespace,
                                       uint64_t episode, uint32_t step, uint16_t robot,
                                       uint16_t robots, const float* data, size_t n) {
  AuthEncoder e = runEncoder("fcmnet/Observation/2", run_nonce, team_namespace);
  e.u64(episode).u32(step).u16(robot).u16(robots).floats(data, n);
  return e.data();
}

std::vector<uint8_t> encodeObservation(uint64_t run_nonce, const std::string& team_namespace,
                                       uint64_t episode, uint32_t step, uint16_t robot,
                                       uint16_t robots, const float* data, size_t n,
                                       const uint8_t* avail, size_t na) {
  if (na == 0)
    return encodeObservation(run_nonce, team_namespace, episode, step, robot, robots, data, n);
  AuthEncoder e = runEncoder("fcmnet/Observation/3", run_nonce, team_namespace);
  e.u64(episode).u32(step).u16(robot).u16(robots).floats(data, n).bytes(avail, na);
  return e.data();
}

std::vector<uint8_t> encodeAction(uint64_t run_nonce, const std::string& team_namespace,
                                  uint64_t episode, uint32_t step, uint16_t robot, uint8_t action,
                                  const float* logits, size_t n, uint32_t weights_version) {
  AuthEncoder e = runEncoder("fcmnet/Action/2", run_nonce, team_namespace);
  e.u64(episode).u32(step).u16(robot).u8(action).floats(logits, n).u32(weights_version);
  return e.data();
}

std::vector<uint8_t> encodeCriticState(uint64_t run_nonce, const std::string& team_namespace,
                                       uint64_t episode, uint32_t step, uint16_t robot,
                                       uint16_t robots, const float* data, size_t n) {
  AuthEncoder e = runEncoder("fcmnet/CriticState/2", run_nonce, team_namespace);
  e.u64(episode).u32(step).u16(robot).u16(robots).floats(data, n);
  return e.data();
}

void ReplayGuard::advance(uint64_t episode, uint32_t step) {
  if (have_) {
    const StepWindow w = stepWindow(true, episode_, step_, episode, step, 0);
    if (w == StepWindow::kPast || w == StepWindow::kCurrent) return;  // not newer
  }
  have_ = true;
  episode_ = episode;
  step_ = step;
  for (auto it = seen_.begin(); it != seen_.end();) {
    const auto& [e, s, sender, channel] = *it;
    (void)sender;
    (void)channel;
    if (stepWindow(true, episode_, step_, e, s, 0) == StepWindow::kPast)
      it = seen_.erase(it);
    else
      ++it;
  }
}

bool ReplayGuard::accept(uint16_t sender, uint64_t episode, uint32_t step, uint8_t channel) {
  const StepWindow w =
      stepWindow(have_, episode_, step_, episode, step, ChainProtocol::kMaxStepsAhead);
  if (w == StepWindow::kPast || w == StepWindow::kTooFar) return false;
  if (seen_.size() >= 4 * ChainProtocol::kMaxBuffered) return false;  // bounded memory
  return seen_.emplace(episode, step, sender, channel).second;
}

}  // namespace fcmnet
