#include "fcmnet/core/weights_signing.h"

#include <fcntl.h>
#include <sodium.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string_view>
#include <vector>

#include "fcmnet/core/team_auth.h"  // initSodium

namespace fcmnet {

static_assert(kWeightsSecretKeyBytes == crypto_sign_SECRETKEYBYTES, "secret key size");
static_assert(kWeightsPublicKeyBytes == crypto_sign_PUBLICKEYBYTES, "public key size");
static_assert(kWeightsSignatureBytes == crypto_sign_BYTES, "signature size");
static_assert(kWeightsSignatureHexDigits == 2 * kWeightsSignatureBytes, "signature digits");

namespace {

void startSodium() {
  try {
    initSodium();
  } catch (const TeamAuthError& e) {
    throw WeightsKeyError(e.what());
  }
}

std::string sysError(const char* what, const std::string& path, const std::string& op, int err) {
  return std::string(what) + " file '" + path + "': " + op + ": " + std::strerror(err);
}

struct Fd {
  int fd = -1;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

/// Reads `n` raw bytes from the key file `path` (`what`: "weights secret key" or "weights public
/// key"), refusing a symbolic link, anything but a regular file, another size, and the mode bits
/// in `forbidden`.
void readKeyFile(const std::string& path, const char* what, uint8_t* out, size_t n,
                 mode_t forbidden, const char* mode_rule) {
  startSodium();
  if (path.empty()) throw WeightsKeyError(std::string(what) + " file: no path given");
  Fd f;
  f.fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
  if (f.fd < 0) {
    const int err = errno;
    throw WeightsKeyError(sysError(
        what, path, err == ELOOP ? "cannot open (a symbolic link is not accepted)" : "cannot open",
        err));
  }
  struct stat st;
  if (::fstat(f.fd, &st) != 0) throw WeightsKeyError(sysError(what, path, "cannot stat", errno));
  if (!S_ISREG(st.st_mode))
    throw WeightsKeyError(std::string(what) + " file '" + path + "': not a regular file");
  if (st.st_mode & forbidden) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
    throw WeightsKeyError(std::string(what) + " file '" + path + "': mode " + mode + " " +
                          mode_rule);
  }
  if (st.st_size != static_cast<off_t>(n))
    throw WeightsKeyError(std::string(what) + " file '" + path +
                          "': " + std::to_string(st.st_size) + " bytes, expected exactly " +
                          std::to_string(n) +
                          " raw bytes (make a key pair with `fcmnet signkey --secret FILE "
                          "--public FILE`)");
  size_t got = 0;
  while (got < n) {
    const ssize_t r = ::read(f.fd, out + got, n - got);
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) throw WeightsKeyError(sysError(what, path, "cannot read", errno));
    if (r == 0) break;
    got += static_cast<size_t>(r);
  }
  if (got != n)
    throw WeightsKeyError(std::string(what) + " file '" + path + "': short read (" +
                          std::to_string(got) + " of " + std::to_string(n) + " bytes)");
}

/// Creates `path` (never overwriting) with `mode` and writes `n` bytes; on failure nothing is left.
void writeKeyFile(const std::string& path, const char* what, const uint8_t* data, size_t n,
                  mode_t mode) {
  if (path.empty()) throw WeightsKeyError(std::string(what) + " file: no path given");
  Fd f;
  f.fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC | O_NOFOLLOW, mode);
  if (f.fd < 0) {
    const int err = errno;
    throw WeightsKeyError(
        sysError(what, path,
                 err == EEXIST ? "cannot create (it exists; a key file is never overwritten)"
                               : "cannot create",
                 err));
  }
  bool ok = ::fchmod(f.fd, mode) == 0;  // whatever the umask
  size_t put = 0;
  while (ok && put < n) {
    const ssize_t w = ::write(f.fd, data + put, n - put);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      ok = false;
      break;
    }
    put += static_cast<size_t>(w);
  }
  ok = ok && ::fsync(f.fd) == 0;
  if (!ok) {
    const int err = errno;
    ::unlink(path.c_str());
    throw WeightsKeyError(sysError(what, path, "cannot write", err));
  }
}

[[noreturn]] void refuse(const std::string& what) {
  throw WeightsSignatureError("weights signature: " + what);
}

bool isLowerHex(std::string_view s) {
  return s.find_first_not_of("0123456789abcdef") == std::string_view::npos;
}

/// Where the `digits` characters after `"key":"` start in `header`: the key must appear exactly
/// once, followed by that many lowercase hex digits and a closing quote. npos when it is absent.
size_t fieldDigits(std::string_view header, const char* key, size_t digits) {
  const std::string prefix = std::string("\"") + key + "\":\"";
  const size_t at = header.find(prefix);
  if (at == std::string_view::npos) return at;
  if (header.find(prefix, at + 1) != std::string_view::npos)
    refuse(std::string("metadata ") + key + " appears more than once in the header");
  const size_t start = at + prefix.size();
  if (header.size() < start + digits + 1 || !isLowerHex(header.substr(start, digits)) ||
      header[start + digits] != '"')
    refuse(std::string("metadata ") + key + " is not " + std::to_string(digits) +
           " lowercase hex digits");
  return start;
}

}  // namespace

WeightsSecretKey::WeightsSecretKey() {
  bytes_.fill(0);
}
WeightsSecretKey::WeightsSecretKey(const std::array<uint8_t, kWeightsSecretKeyBytes>& bytes)
    : bytes_(bytes) {}
WeightsSecretKey::WeightsSecretKey(const WeightsSecretKey& o) : bytes_(o.bytes_) {}
WeightsSecretKey& WeightsSecretKey::operator=(const WeightsSecretKey& o) {
  bytes_ = o.bytes_;
  return *this;
}
WeightsSecretKey::~WeightsSecretKey() {
  sodium_memzero(bytes_.data(), bytes_.size());
}

void randomWeightsKeyPair(WeightsSecretKey& secret, WeightsPublicKey& pub) {
  startSodium();
  std::array<uint8_t, kWeightsSecretKeyBytes> sk;
  crypto_sign_keypair(pub.data(), sk.data());
  secret = WeightsSecretKey(sk);
  sodium_memzero(sk.data(), sk.size());
}

WeightsPublicKey makeWeightsKeyPair(const std::string& secret_path,
                                    const std::string& public_path) {
  if (secret_path == public_path)
    throw WeightsKeyError("weights key pair: the secret and the public key need two files, not '" +
                          secret_path + "' twice");
  WeightsSecretKey sk;
  WeightsPublicKey pk;
  randomWeightsKeyPair(sk, pk);
  writeKeyFile(secret_path, "weights secret key", sk.data(), kWeightsSecretKeyBytes, 0600);
  try {
    writeKeyFile(public_path, "weights public key", pk.data(), pk.size(), 0644);
  } catch (...) {
    ::unlink(secret_path.c_str());
    throw;
  }
  return pk;
}

WeightsSecretKey loadWeightsSecretKey(const std::string& path) {
  std::array<uint8_t, kWeightsSecretKeyBytes> b;
  readKeyFile(path, "weights secret key", b.data(), b.size(), S_IRWXG | S_IRWXO,
              ("gives the group or others access; the key must be readable by its owner only "
               "(chmod 600 '" +
               path + "')")
                  .c_str());
  WeightsSecretKey k(b);
  sodium_memzero(b.data(), b.size());
  // libsodium's secret key is the seed followed by the public key: a file whose halves do not
  // belong together (damaged, or not a weights secret key) would sign with a key nobody has.
  std::array<uint8_t, crypto_sign_SEEDBYTES> seed;
  crypto_sign_ed25519_sk_to_seed(seed.data(), k.data());
  WeightsPublicKey pk;
  std::array<uint8_t, kWeightsSecretKeyBytes> again;
  crypto_sign_seed_keypair(pk.data(), again.data(), seed.data());
  const bool same = sodium_memcmp(again.data(), k.data(), again.size()) == 0;
  sodium_memzero(seed.data(), seed.size());
  sodium_memzero(again.data(), again.size());
  if (!same)
    throw WeightsKeyError("weights secret key file '" + path +
                          "': not a weights secret key (its public half does not match its seed)");
  return k;
}

WeightsPublicKey loadWeightsPublicKey(const std::string& path) {
  WeightsPublicKey k;
  readKeyFile(path, "weights public key", k.data(), k.size(), S_IWGRP | S_IWOTH,
              "lets the group or others write it; whoever can replace the public key can make "
              "robots take their weights (chmod 644)");
  return k;
}

WeightsPublicKey publicKeyOf(const WeightsSecretKey& secret) {
  WeightsPublicKey pk;
  crypto_sign_ed25519_sk_to_pk(pk.data(), secret.data());
  return pk;
}

std::string signWeights(const WeightsFile& w, uint32_t version, const WeightsSecretKey& key) {
  startSodium();
  return saveSignedWeightsToBytes(w, version, [&key](const std::string& bytes) {
    std::string m(kWeightsSignatureDomain);
    m.push_back('\0');
    m += bytes;  // the signature's and the file CRC's digits are still zeros here
    std::array<uint8_t, 64> sig;
    crypto_sign_detached(sig.data(), nullptr, reinterpret_cast<const unsigned char*>(m.data()),
                         m.size(), key.data());
    return sig;
  });
}

uint32_t verifyWeightsSignature(const void* data, size_t size, const WeightsPublicKey& key) {
  startSodium();
  const char* p = static_cast<const char*>(data);
  if (size < 8) refuse("file has " + std::to_string(size) + " bytes, too short to be signed");
  uint64_t n = 0;
  for (int i = 0; i < 8; ++i) n |= uint64_t(static_cast<unsigned char>(p[i])) << (8 * i);
  if (n < 2 || n > size - 8 || n > kMaxHeaderBytes)
    refuse("header length " + std::to_string(n) + " out of bounds (file has " +
           std::to_string(size) + " bytes)");
  const std::string_view header(p + 8, n);
  const size_t sig_at = fieldDigits(header, kWeightsSignatureKey, kWeightsSignatureHexDigits);
  if (sig_at == std::string_view::npos)
    refuse(
        "unsigned weights (no metadata signature; sign with the trainer's "
        "~weights_secret_key_file or fcmnet export --sign)");
  const size_t crc_at = fieldDigits(header, kWeightsFileCrcKey, 8);
  if (crc_at == std::string_view::npos) refuse("a signed file must hold metadata file_crc32");
  std::array<uint8_t, kWeightsSignatureBytes> sig;
  for (size_t i = 0; i < sig.size(); ++i) {
    char two[3] = {header[sig_at + 2 * i], header[sig_at + 2 * i + 1], 0};
    sig[i] = static_cast<uint8_t>(std::strtoul(two, nullptr, 16));
  }
  const size_t domain = std::strlen(kWeightsSignatureDomain) + 1;
  std::vector<unsigned char> m(domain + size);
  std::memcpy(m.data(), kWeightsSignatureDomain, domain);  // with its terminating zero
  std::memcpy(m.data() + domain, p, size);
  std::memset(m.data() + domain + 8 + sig_at, '0', kWeightsSignatureHexDigits);
  std::memset(m.data() + domain + 8 + crc_at, '0', 8);
  if (crypto_sign_verify_detached(sig.data(), m.data(), m.size(), key.data()) != 0)
    refuse(
        "the signature does not verify under ~weights_public_key (signed with another key, "
        "or the file altered)");
  // Authentic from here on: the signed version, as the signer wrote it.
  const std::string prefix = std::string("\"") + kWeightsSignedVersionKey + "\":\"";
  const size_t v_at = header.find(prefix);
  if (v_at == std::string_view::npos) refuse("signed, but without metadata signed_version");
  const size_t start = v_at + prefix.size(), end = header.find('"', start);
  const std::string_view digits =
      end == std::string_view::npos ? std::string_view() : header.substr(start, end - start);
  if (digits.empty() || digits.size() > 10 ||
      digits.find_first_not_of("0123456789") != std::string_view::npos)
    refuse("metadata signed_version is not a version");
  const unsigned long long v = std::strtoull(std::string(digits).c_str(), nullptr, 10);
  if (v > 0xffffffffULL) refuse("metadata signed_version is not a version");
  return static_cast<uint32_t>(v);
}

}  // namespace fcmnet
