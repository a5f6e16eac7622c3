// `fcmnet keygen --out FILE`: writes a fresh team key (32 random bytes, mode 0600; an existing
// file is never overwritten) for ~team_key_file (docs/security.md). Copy the same file to every
// robot's machine.
#include <iostream>

#include "command.h"
#include "fcmnet/core/team_auth.h"

namespace fcmnet::tools {
namespace {

int runKeygen(Args& args) {
  const std::string out = args.requiredStr("out");
  args.finish();
  if (!args.positional().empty()) throw UsageError("keygen takes no arguments besides --out");
  try {
    makeTeamKey(out);
  } catch (const TeamAuthError& e) {
    std::cerr << "fcmnet keygen: " << e.what() << "\n";
    return 1;
  }
  std::cout << "wrote a team key to " << out
            << " (mode 0600): give every robot the same file as ~team_key_file\n";
  return 0;
}

}  // namespace

FCMNET_COMMAND({"keygen",
                "write a fresh team key file (for ~team_key_file)",
                "--out FILE   (32 random bytes, mode 0600; never overwrites a file)",
                &runKeygen,
                {}});

}  // namespace fcmnet::tools
