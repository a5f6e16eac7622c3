#include "fcmnet/train/curriculum.h"

#include <algorithm>
#include <cstring>
#include <limits>
#include <stdexcept>

namespace fcmnet::train {

void RecentEpisodes::record(int length, bool success) {
  window_.emplace_back(length, success);
  if (window_.size() > capacity_) window_.pop_front();
  ++total_;
}

double RecentEpisodes::meanLength() const {
  if (window_.empty()) return std::numeric_limits<double>::quiet_NaN();
  double l = 0;
  for (const auto& e : window_) l += e.first;
  return l / window_.size();
}

double RecentEpisodes::successRate() const {
  if (window_.empty()) return std::numeric_limits<double>::quiet_NaN();
  double s = 0;
  for (const auto& e : window_) s += e.second ? 1 : 0;
  return s / window_.size();
}

std::string RecentEpisodes::saveWindow() const {
  std::string bytes;
  for (const auto& [len, ok] : window_) {
    const int32_t v[2] = {len, ok ? 1 : 0};
    bytes.append(reinterpret_cast<const char*>(v), sizeof(v));
  }
  return bytes;
}

void RecentEpisodes::restore(const std::string& window, int64_t total) {
  if (window.size() % 8 != 0)
    throw std::invalid_argument("recent episodes: " + std::to_string(window.size()) +
                                " bytes are not whole episodes of 8 bytes");
  window_.clear();
  for (size_t off = 0; off < window.size(); off += 8) {
    int32_t v[2];
    std::memcpy(v, window.data() + off, sizeof(v));
    window_.emplace_back(v[0], v[1] != 0);
  }
  total_ = total;
}

Curriculum::Curriculum(const CurriculumSection& c, double final_radius_m)
    : c_(c),
      final_radius_(final_radius_m),
      radius_(c.enabled ? c.start_radius_m : final_radius_m) {}

void Curriculum::record(bool success) {
  window_.push_back(success);
  if (int(window_.size()) > c_.window_episodes) window_.pop_front();
}

bool Curriculum::maybeShrink() {
  if (!c_.enabled || radius_ <= final_radius_) return false;
  if (int(window_.size()) < c_.window_episodes) return false;
  int succ = 0;
  for (bool s : window_) succ += s ? 1 : 0;
  if (double(succ) / window_.size() < c_.success_threshold) return false;
  radius_ = std::max(final_radius_, radius_ * c_.shrink_factor);
  window_.clear();
  return true;
}

std::string Curriculum::saveWindow() const {
  std::string bytes;
  for (bool ok : window_) bytes.push_back(ok ? '\1' : '\0');
  return bytes;
}

void Curriculum::restore(double radius_m, const std::string& window) {
  radius_ = radius_m;
  window_.clear();
  for (char ok : window) window_.push_back(ok != 0);
}

}  // namespace fcmnet::train
