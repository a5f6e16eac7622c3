// Signed weight files (fcmnet/core/weights_signing.h) without ROS: a signed file verifies under its
// key and returns its signed version; an unsigned file, another key, a forged version and every
// single-bit change of the file are refused (a change of the file CRC's own digits, which the
// signature leaves out, by the loader's CRC); signed files load like unsigned ones; the key files'
// errors (modes, sizes, links, an existing file, a damaged secret key).
#include <gtest/gtest.h>
#include <sodium.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <string>

#include "fcmnet/core/init.h"
#include "fcmnet/core/network.h"
#include "fcmnet/core/weights_signing.h"
#include "model_test_util.h"
#include "test_util.h"

namespace fcmnet {
namespace {

/// A temporary path of this process alone (ctest may run tests side by side).
std::string tempPath(const std::string& name) {
  return test::tempPath("sign_" + name);
}

WeightsFile smallFile(uint64_t seed = 1) {
  WeightsFile w;
  w.config = test::smallConfig();
  w.actor = Parameters<float>(actorSpec(w.config).layout());
  w.critic = Parameters<float>(criticSpec(w.config).layout());
  initParameters(actorSpec(w.config), w.actor, seed);
  initParameters(criticSpec(w.config), w.critic, seed + 1);
  return w;
}

struct Keys {
  WeightsSecretKey secret;
  WeightsPublicKey pub{};
  Keys() { randomWeightsKeyPair(secret, pub); }
};

std::string verifyError(const std::string& bytes, const WeightsPublicKey& key) {
  try {
    verifyWeightsSignature(bytes, key);
  } catch (const WeightsSignatureError& e) {
    return e.what();
  }
  return "";
}

std::string loadError(const std::string& bytes) {
  try {
    loadWeightsFromBytes(bytes);
  } catch (const WeightsError& e) {
    return e.what();
  }
  return "";
}

TEST(WeightsSigning, SignedFileVerifiesAndLoads) {
  const Keys k;
  const WeightsFile w = smallFile();
  const std::string plain = saveWeightsToBytes(w);
  const std::string signed_bytes = signWeights(w, 7, k.secret);
  EXPECT_EQ(verifyWeightsSignature(signed_bytes, k.pub), 7u);
  EXPECT_EQ(verifyWeightsSignature(signWeights(w, 4294967295u, k.secret), k.pub), 4294967295u);
  // Loads as an unsigned file does, with the signed version reported.
  const WeightsFile s = loadWeightsFromBytes(signed_bytes, &w.config);
  EXPECT_TRUE(s.is_signed);
  EXPECT_EQ(s.signed_version, 7u);
  EXPECT_EQ(s.format_version, kWeightsVersion);
  ASSERT_EQ(s.actor.size(), w.actor.size());
  EXPECT_EQ(0, std::memcmp(s.actor.data(), w.actor.data(), w.actor.size() * sizeof(float)));
  EXPECT_EQ(0, std::memcmp(s.critic.data(), w.critic.data(), w.critic.size() * sizeof(float)));
  // An unsigned file is what it was: no signature keys, and refused by the verifier.
  EXPECT_EQ(plain.find(kWeightsSignatureKey), std::string::npos);
  EXPECT_FALSE(loadWeightsFromBytes(plain).is_signed);
  EXPECT_NE(verifyError(plain, k.pub).find("unsigned weights"), std::string::npos)
      << verifyError(plain, k.pub);
  // Re-saving a signed file's content writes the unsigned file.
  EXPECT_EQ(saveWeightsToBytes(s), plain);
  // Actor-only files are signed alike.
  WeightsFile a = w;
  a.has_critic = false;
  a.critic = Parameters<float>();
  EXPECT_EQ(verifyWeightsSignature(signWeights(a, 2, k.secret), k.pub), 2u);
  // Deterministic (Ed25519): the same file, version and key give the same bytes.
  EXPECT_EQ(signWeights(w, 7, k.secret), signed_bytes);
}

TEST(WeightsSigning, AnotherKeyOrAForgedVersionIsRefused) {
  const Keys k, attacker;
  const WeightsFile w = smallFile();
  const std::string good = signWeights(w, 3, k.secret);
  // Signed by someone else (a well-formed file with a valid signature under another key).
  const std::string other = signWeights(w, 4294967295u, attacker.secret);
  EXPECT_EQ(verifyWeightsSignature(other, attacker.pub), 4294967295u);
  EXPECT_NE(verifyError(other, k.pub).find("does not verify"), std::string::npos);
  // The genuine signature pasted onto a file claiming a huge version.
  const std::string sig_prefix = std::string("\"") + kWeightsSignatureKey + "\":\"";
  const std::string genuine =
      good.substr(good.find(sig_prefix) + sig_prefix.size(), kWeightsSignatureHexDigits);
  std::string forged = saveSignedWeightsToBytes(
      w, 4294967295u, [](const std::string&) { return std::array<uint8_t, 64>{}; });
  const size_t at = forged.find(sig_prefix) + sig_prefix.size();
  forged.replace(at, kWeightsSignatureHexDigits, genuine);
  EXPECT_NE(verifyError(forged, k.pub).find("does not verify"), std::string::npos);
  // The same with the version's digits edited in place ("3" -> "9": same length).
  std::string edited = good;
  const std::string v_key = std::string("\"") + kWeightsSignedVersionKey + "\":\"3\"";
  ASSERT_NE(edited.find(v_key), std::string::npos);
  edited[edited.find(v_key) + v_key.size() - 2] = '9';
  EXPECT_NE(verifyError(edited, k.pub).find("does not verify"), std::string::npos);
  // A signature of the same bytes without the domain string is no weights signature.
  const std::string domainless = saveSignedWeightsToBytes(w, 3, [&k](const std::string& b) {
    std::array<uint8_t, 64> sig{};
    crypto_sign_detached(sig.data(), nullptr, reinterpret_cast<const unsigned char*>(b.data()),
                         b.size(), k.secret.data());
    return sig;
  });
  EXPECT_NE(verifyError(domainless, k.pub).find("does not verify"), std::string::npos);
}

// Every single-bit change of a signed file's length and header (the tensor entries and the whole
// metadata: model config, signed_version, signature, CRCs), and one bit of every 16th data byte
// (the data is hashed as the header is; every bit of it would cost a minute on a loaded machine),
// is refused: by the signature, or (for the 8 digits of file_crc32, which the signature leaves
// out) by the loader's whole-file CRC. None both verifies and loads.
TEST(WeightsSigning, EveryBitFlipIsRefused) {
  const Keys k;
  const std::string good = signWeights(smallFile(), 5, k.secret);
  uint64_t n = 0;
  std::memcpy(&n, good.data(), 8);
  const size_t header_end = 8 + n;
  const std::string crc_prefix = std::string("\"") + kWeightsFileCrcKey + "\":\"";
  const size_t crc_at = good.find(crc_prefix) + crc_prefix.size();
  size_t by_signature = 0, by_crc = 0, flips = 0;
  std::string first_accepted;
  for (size_t pos = 0; pos < good.size(); pos += pos < header_end ? 1 : 16)
    for (int bit = 0; bit < 8; ++bit) {
      if (pos >= header_end && bit != int(pos / 16 % 8)) continue;
      ++flips;
      std::string m = good;
      m[pos] = static_cast<char>(m[pos] ^ (1u << bit));
      if (!verifyError(m, k.pub).empty()) {
        ++by_signature;
        continue;
      }
      if (loadError(m).find("CRC-32 mismatch") != std::string::npos) {
        ++by_crc;
        EXPECT_TRUE(pos >= crc_at && pos < crc_at + 8) << "byte " << pos;
        continue;
      }
      if (first_accepted.empty())
        first_accepted = "byte " + std::to_string(pos) + " bit " + std::to_string(bit);
    }
  EXPECT_EQ(first_accepted, "") << "a flipped bit was accepted";
  EXPECT_EQ(by_signature + by_crc, flips);
  EXPECT_GE(flips, header_end * 8);
  EXPECT_GT(by_crc, 0u);  // the CRC digits' flips that stay hex digits
  EXPECT_LE(by_crc, size_t(8 * 8));
}

TEST(WeightsSigning, MalformedSignatureFields) {
  const Keys k;
  const std::string good = signWeights(smallFile(), 5, k.secret);
  const std::string sig_prefix = std::string("\"") + kWeightsSignatureKey + "\":\"";
  // Upper-case digits (the same value) are refused before the signature is checked.
  std::string upper = good;
  const size_t at = upper.find(sig_prefix) + sig_prefix.size();
  size_t letter = at;
  while (upper[letter] < 'a') ++letter;
  upper[letter] = static_cast<char>(upper[letter] - 'a' + 'A');
  EXPECT_NE(verifyError(upper, k.pub).find("lowercase hex"), std::string::npos)
      << verifyError(upper, k.pub);
  // Too short to hold a header; header length out of bounds.
  EXPECT_NE(verifyError("abc", k.pub).find("too short"), std::string::npos);
  std::string huge = good;
  huge[7] = 0x7f;
  EXPECT_NE(verifyError(huge, k.pub).find("out of bounds"), std::string::npos);
}

mode_t modeOf(const std::string& path) {
  struct stat st;
  EXPECT_EQ(::stat(path.c_str(), &st), 0) << path;
  return st.st_mode & 07777;
}

std::string keyError(const std::function<void()>& f) {
  try {
    f();
  } catch (const WeightsKeyError& e) {
    return e.what();
  }
  return "";
}

TEST(WeightsSigning, KeyFiles) {
  const std::string sk = tempPath("w.secret"), pk = tempPath("w.pub");
  std::remove(sk.c_str());
  std::remove(pk.c_str());
  const WeightsPublicKey made = makeWeightsKeyPair(sk, pk);
  EXPECT_EQ(modeOf(sk), 0600u);
  EXPECT_EQ(modeOf(pk), 0644u);
  const WeightsSecretKey secret = loadWeightsSecretKey(sk);
  const WeightsPublicKey pub = loadWeightsPublicKey(pk);
  EXPECT_EQ(pub, made);
  EXPECT_EQ(publicKeyOf(secret), pub);
  EXPECT_EQ(verifyWeightsSignature(signWeights(smallFile(), 1, secret), pub), 1u);
  // Never overwritten; nothing left behind when the second file cannot be made.
  EXPECT_NE(keyError([&] { makeWeightsKeyPair(sk, tempPath("other.pub")); }).find("exists"),
            std::string::npos);
  const std::string sk2 = tempPath("w2.secret");
  std::remove(sk2.c_str());
  EXPECT_NE(keyError([&] { makeWeightsKeyPair(sk2, pk); }).find("exists"), std::string::npos);
  EXPECT_NE(::access(sk2.c_str(), F_OK), 0) << "the secret key of a failed pair was left behind";
  EXPECT_NE(keyError([&] { makeWeightsKeyPair(sk2, sk2); }).find("two files"), std::string::npos);
  // A secret key others can read; a public key others can write.
  ASSERT_EQ(::chmod(sk.c_str(), 0640), 0);
  EXPECT_NE(keyError([&] { loadWeightsSecretKey(sk); }).find("mode 0640"), std::string::npos);
  ASSERT_EQ(::chmod(sk.c_str(), 0600), 0);
  ASSERT_EQ(::chmod(pk.c_str(), 0666), 0);
  EXPECT_NE(keyError([&] { loadWeightsPublicKey(pk); }).find("mode 0666"), std::string::npos);
  ASSERT_EQ(::chmod(pk.c_str(), 0444), 0);
  EXPECT_EQ(loadWeightsPublicKey(pk), pub);  // read-only for all is fine
  // The wrong file for the wrong parameter: sizes differ.
  EXPECT_NE(keyError([&] { loadWeightsPublicKey(sk); }).find("64 bytes, expected exactly 32"),
            std::string::npos);
  ASSERT_EQ(::chmod(pk.c_str(), 0600), 0);
  EXPECT_NE(keyError([&] { loadWeightsSecretKey(pk); }).find("32 bytes, expected exactly 64"),
            std::string::npos);
  // A link, a missing file, a directory.
  const std::string link = tempPath("w.link");
  std::remove(link.c_str());
  ASSERT_EQ(::symlink(pk.c_str(), link.c_str()), 0);
  EXPECT_NE(keyError([&] { loadWeightsPublicKey(link); }).find("symbolic link"), std::string::npos);
  EXPECT_NE(keyError([&] { loadWeightsPublicKey(tempPath("missing")); }).find("cannot open"),
            std::string::npos);
  EXPECT_NE(keyError([&] { loadWeightsPublicKey(::testing::TempDir()); }).find("regular file"),
            std::string::npos);
  // A damaged secret key (a flipped bit of its public half): refused, not signing with a key
  // nobody can verify.
  const std::string bad = tempPath("bad.secret");
  std::remove(bad.c_str());
  {
    std::ifstream in(sk, std::ios::binary);
    std::string b((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    b[40] ^= 0x10;
    std::ofstream out(bad, std::ios::binary);
    out << b;
  }
  ASSERT_EQ(::chmod(bad.c_str(), 0600), 0);
  EXPECT_NE(keyError([&] { loadWeightsSecretKey(bad); }).find("not a weights secret key"),
            std::string::npos);
  for (const std::string& f : {sk, pk, link, bad}) std::remove(f.c_str());
}

}  // namespace
}  // namespace fcmnet
