#include "fcmnet/train/worker_pacing.h"

#include "fcmnet/core/random.h"

namespace fcmnet::train {

ArenaSeeds workerArenaSeeds(int64_t seed_param, uint64_t run_seed, uint64_t id_hash,
                            uint64_t session, uint64_t resets) {
  ArenaSeeds s;
  if (seed_param >= 0) {
    s.arena = resets == 0 ? uint64_t(seed_param) : counterHash(uint64_t(seed_param), resets);
    s.key = uint64_t(seed_param);
  } else {
    s.arena = s.key = counterHash(run_seed, id_hash, session, resets);
  }
  return s;
}

}  // namespace fcmnet::train
