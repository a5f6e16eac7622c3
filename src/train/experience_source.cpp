#include "fcmnet/train/experience_source.h"

namespace fcmnet::train {

namespace {

class ArenaExperience final : public ExperienceSource {
 public:
  ArenaExperience(const TrainOptions& opts, int arenas, int threads)
      : key_seed_(uint64_t(opts.run.seed)), collector_(opts, arenas, threads) {}
  void restart(double success_radius_m, uint64_t seed) override {
    collector_.reset(success_radius_m, seed, key_seed_);
  }
  void setBitDrop(int from, double prob) override { collector_.setBitDrop(from, prob); }
  void collect(const Parameters<float>& actor, const Parameters<float>& critic,
               const ValueNormalizer& vnorm, RolloutStorage* out, CollectInfo* info) override {
    collector_.collect(actor, critic, vnorm, out, info);
  }
  std::string saveState() const override { return collector_.saveState(); }
  void restoreState(const std::string& bytes) override { collector_.restoreState(bytes); }

 private:
  uint64_t key_seed_;
  RolloutCollector collector_;
};

}  // namespace

std::unique_ptr<ExperienceSource> arenaExperience(const TrainOptions& opts, int arenas,
                                                  int threads) {
  return std::make_unique<ArenaExperience>(opts, arenas, threads);
}

}  // namespace fcmnet::train
