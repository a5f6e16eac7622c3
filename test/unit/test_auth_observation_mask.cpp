// The action mask in an observation's tag (team_auth.h encodeObservation with avail_actions): a
// path-finding observation (no mask) encodes as before, bit for bit; a mask cannot be added,
// removed or changed without the encoding changing.
#include <gtest/gtest.h>

#include <vector>

#include "fcmnet/core/team_auth.h"

namespace fcmnet {
namespace {

TEST(ObservationMaskTag, NoMaskIsThePathFindingEncodingAndAMaskIsInTheEncoding) {
  const float d[3] = {0.5f, -1.f, 2.f};
  const auto plain = encodeObservation(7, "/", 1, 2, 0, 3, d, 3);
  EXPECT_EQ(encodeObservation(7, "/", 1, 2, 0, 3, d, 3, nullptr, 0), plain);
  const uint8_t m[4] = {0, 1, 1, 0}, m2[4] = {0, 1, 0, 0}, m3[3] = {0, 1, 1};
  const auto masked = encodeObservation(7, "/", 1, 2, 0, 3, d, 3, m, 4);
  EXPECT_NE(masked, plain);
  EXPECT_NE(encodeObservation(7, "/", 1, 2, 0, 3, d, 3, m2, 4), masked);
  EXPECT_NE(encodeObservation(7, "/", 1, 2, 0, 3, d, 3, m3, 3), masked);
  EXPECT_NE(encodeObservation(8, "/", 1, 2, 0, 3, d, 3, m, 4), masked);  // the run too
  EXPECT_EQ(encodeObservation(7, "/", 1, 2, 0, 3, d, 3, m, 4), masked);
  // The mask's bytes cannot pass for the data's: the domains differ.
  const float d4[4] = {0.5f, -1.f, 2.f, 0.f};
  EXPECT_NE(encodeObservation(7, "/", 1, 2, 0, 3, d4, 4), masked);
}

}  // namespace
}  // namespace fcmnet
