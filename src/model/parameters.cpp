#include "fcmnet/core/parameters.h"

namespace fcmnet {

size_t ParameterLayout::add(const std::string& name, std::vector<int> shape) {
  if (tryFind(name)) throw std::invalid_argument("ParameterLayout: duplicate tensor " + name);
  TensorInfo t;
  t.name = name;
  t.shape = std::move(shape);
  t.offset = size_;
  t.size = 1;
  for (int d : t.shape) t.size *= static_cast<size_t>(d);
  size_ += t.size;
  tensors_.push_back(std::move(t));
  return tensors_.back().offset;
}

const TensorInfo* ParameterLayout::tryFind(const std::string& name) const {
  for (const auto& t : tensors_)
    if (t.name == name) return &t;
  return nullptr;
}

const TensorInfo& ParameterLayout::find(const std::string& name) const {
  const TensorInfo* t = tryFind(name);
  if (!t) throw std::out_of_range("no tensor named '" + name + "'");
  return *t;
}

}  // namespace fcmnet
