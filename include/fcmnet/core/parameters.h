#pragma once
/// @file parameters.h
/// The parameters of one network as ONE contiguous flat array with named views. Gradients and
/// optimizer state use the same layout, so Adam and global-norm clipping work on flat arrays.

#include <algorithm>
#include <cstddef>
#include <stdexcept>
#include <string>
#include <vector>

namespace fcmnet {

/// A named view into a flat parameter array: row-major `shape`, elements [offset, offset+size).
struct TensorInfo {
  std::string name;
  std::vector<int> shape;
  size_t offset = 0;
  size_t size = 0;
};

/// The tensors of a network in their flat order (the order they appear in the flat array).
class ParameterLayout {
 public:
  /// Appends a tensor; returns its offset.
  size_t add(const std::string& name, std::vector<int> shape);
  const std::vector<TensorInfo>& tensors() const { return tensors_; }
  size_t size() const { return size_; }
  /// @throw std::out_of_range naming the tensor when it does not exist.
  const TensorInfo& find(const std::string& name) const;
  const TensorInfo* tryFind(const std::string& name) const;

 private:
  std::vector<TensorInfo> tensors_;
  size_t size_ = 0;
};

/// A flat array of `T` laid out by a ParameterLayout (parameters, gradients, Adam moments).
template <typename T>
class Parameters {
 public:
  Parameters() = default;
  explicit Parameters(const ParameterLayout& layout)
      : layout_(layout), data_(layout.size(), T(0)) {}

  T* data() { return data_.data(); }
  const T* data() const { return data_.data(); }
  size_t size() const { return data_.size(); }
  const std::vector<TensorInfo>& tensors() const { return layout_.tensors(); }
  const ParameterLayout& layout() const { return layout_; }
  /// Pointer to the first element of a named tensor. @throw std::out_of_range.
  T* tensor(const std::string& name) { return data_.data() + layout_.find(name).offset; }
  const T* tensor(const std::string& name) const {
    return data_.data() + layout_.find(name).offset;
  }
  void setZero() { std::fill(data_.begin(), data_.end(), T(0)); }

  /// Element-wise conversion to another scalar type (e.g. float weights -> double for checks).
  template <typename U>
  Parameters<U> cast() const {
    Parameters<U> out(layout_);
    for (size_t i = 0; i < data_.size(); ++i) out.data()[i] = static_cast<U>(data_[i]);
    return out;
  }

 private:
  ParameterLayout layout_;
  std::vector<T> data_;
};

}  // namespace fcmnet
