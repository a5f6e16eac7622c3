#include "fcmnet/core/run_follow.h"

namespace fcmnet {

namespace {
constexpr const char* kAnnouncementDomain = "fcmnet/RunAnnouncement/1";
}  // namespace

AuthTag runAnnouncementTag(const TeamKey& key, const AnnouncedRun& a) {
  RunTagger t(key, kAnnouncementDomain, RunIdentity{a.run_nonce, a.team_namespace}, a.started_ns);
  return t.finish();
}

AnnouncedRun makeRunAnnouncement(const TeamKey& key, const RunIdentity& run, uint64_t started_ns) {
  AnnouncedRun a;
  a.run_nonce = run.nonce;
  a.team_namespace = run.team_namespace;
  a.started_ns = started_ns;
  const AuthTag t = runAnnouncementTag(key, a);
  a.mac.assign(t.begin(), t.end());
  return a;
}

RunFollower::Verdict RunFollower::offer(const TeamKey* key, const AnnouncedRun& a, bool own) {
  const Verdict v = judge(key, a, own);
  if (v == Verdict::kRepeat) return v;
  if (v != Verdict::kAdopted) {
    ++refused_;
    return v;
  }
  run_ = RunIdentity{a.run_nonce, ns_};
  started_ns_ = a.started_ns;
  ++adopted_;
  return v;
}

RunFollower::Verdict RunFollower::judge(const TeamKey* key, const AnnouncedRun& a, bool own) const {
  // The namespace first, before any tag is computed (it is in the tag too).
  if (a.team_namespace != ns_) return Verdict::kOtherTeam;
  if (!key || a.run_nonce == 0) return Verdict::kUnauthenticated;
  if (!own) {
    if (a.mac.size() != kAuthTagBytes) return Verdict::kUnauthenticated;
    RunTagger t(*key, kAnnouncementDomain, RunIdentity{a.run_nonce, ns_}, a.started_ns);
    if (!t.verify(a.mac.data(), a.mac.size())) return Verdict::kUnauthenticated;
  }
  if (run_.known() && a.run_nonce == run_.nonce && a.started_ns == started_ns_)
    return Verdict::kRepeat;
  if (run_.known() && a.started_ns <= started_ns_) return Verdict::kOlder;
  return Verdict::kAdopted;
}

}  // namespace fcmnet
