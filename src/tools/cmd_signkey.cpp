// `fcmnet signkey --secret FILE --public FILE`: writes a fresh Ed25519 key pair for signed weights
// (docs/security.md): the secret key (mode 0600) for the trainer's ~weights_secret_key_file and
// `fcmnet export --sign`, the public key (mode 0644) for the robots' ~weights_public_key. Existing
// files are never overwritten.
#include <iostream>

#include "command.h"
#include "fcmnet/core/weights_signing.h"

namespace fcmnet::tools {
namespace {

int runSignkey(Args& args) {
  const std::string secret = args.requiredStr("secret");
  const std::string pub = args.requiredStr("public");
  args.finish();
  if (!args.positional().empty())
    throw UsageError("signkey takes no arguments besides --secret and --public");
  try {
    makeWeightsKeyPair(secret, pub);
  } catch (const WeightsKeyError& e) {
    std::cerr << "fcmnet signkey: " << e.what() << "\n";
    return 1;
  }
  std::cout << "wrote a weights signing key to " << secret
            << " (mode 0600: the trainer's ~weights_secret_key_file, fcmnet export --sign) and its "
               "public key to "
            << pub << " (mode 0644: every robot's ~weights_public_key)\n";
  return 0;
}

}  // namespace

FCMNET_COMMAND({"signkey",
                "write a fresh key pair for signed weights",
                "--secret FILE --public FILE\n"
                "  FILE of --secret: 64 bytes, mode 0600 (the trainer's ~weights_secret_key_file,\n"
                "  fcmnet export --sign); FILE of --public: 32 bytes, mode 0644 (the robots'\n"
                "  ~weights_public_key). Never overwrites a file.",
                &runSignkey,
                {}});

}  // namespace fcmnet::tools
