#pragma once
// The training options' table (internal to src/train): one Field per key, in file order. The
// table is option_table.cpp (one function per section); train_options.cpp parses, validates and
// writes options through it.

#include <functional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "fcmnet/train/train_options.h"

namespace fcmnet::train::option_table {

enum class Kind { kInt, kReal, kBool, kChoice, kEnum, kString };

/// One configuration key: its dotted name, type, range and how to reach it in TrainOptions.
struct Field {
  std::string key;  // "section.name"
  Kind kind;
  double min = 0, max = 0;           // kInt / kReal, inclusive
  bool min_open = false;             // kReal: (min, max]
  std::vector<std::string> choices;  // kChoice, kEnum: the allowed words
  std::function<void*(TrainOptions&)> ref;
  std::string doc;
  bool is64 = false;  // kInt: int64_t (else int)
  // kEnum: sets the field from its word (false for a word that is not one of `choices`), and
  // spells it.
  std::function<bool(TrainOptions&, const std::string&)> set_enum = nullptr;
  std::function<std::string(const TrainOptions&)> get_enum = nullptr;
};

/// The shortest decimal that reads back to the same double, with a "." (16 -> 16.0).
std::string formatReal(double v);
/// "[min, max]" (or "(min, max]") of a numeric field.
std::string formatRange(const Field& f);

template <typename Getter>
Field intField(const std::string& key, Getter get, int64_t min, int64_t max, std::string doc) {
  using T = std::remove_reference_t<decltype(get(std::declval<TrainOptions&>()))>;
  static_assert(std::is_same_v<T, int> || std::is_same_v<T, int64_t>, "integer field type");
  Field f{key, Kind::kInt, double(min), double(max), false, {}, nullptr, std::move(doc)};
  f.ref = [get](TrainOptions& o) -> void* { return &get(o); };
  f.is64 = std::is_same_v<T, int64_t>;
  return f;
}
template <typename Getter>
Field realField(const std::string& key, Getter get, double min, double max, std::string doc,
                bool min_open = false) {
  Field f{key, Kind::kReal, min, max, min_open, {}, nullptr, std::move(doc)};
  f.ref = [get](TrainOptions& o) -> void* { return &get(o); };
  return f;
}
template <typename Getter>
Field boolField(const std::string& key, Getter get, std::string doc) {
  Field f{key, Kind::kBool, 0, 0, false, {}, nullptr, std::move(doc)};
  f.ref = [get](TrainOptions& o) -> void* { return &get(o); };
  return f;
}
template <typename Getter>
Field choiceField(const std::string& key, Getter get, std::vector<std::string> choices,
                  std::string doc) {
  Field f{key, Kind::kChoice, 0, 0, false, std::move(choices), nullptr, std::move(doc)};
  f.ref = [get](TrainOptions& o) -> void* { return &get(o); };
  return f;
}

/// A choice held as an enum E: `values` in the order messages list them, each written as
/// toString(value) and read back by `parse`.
template <typename Getter, typename E>
Field enumField(const std::string& key, Getter get,
                E (*parse)(std::string_view, const std::string&), const std::vector<E>& values,
                std::string doc) {
  std::vector<std::string> words;
  for (const E e : values) words.push_back(toString(e));
  Field f{key, Kind::kEnum, 0, 0, false, std::move(words), nullptr, std::move(doc)};
  f.ref = [get](TrainOptions& o) -> void* { return &get(o); };
  f.set_enum = [get, parse, key](TrainOptions& o, const std::string& s) {
    try {
      get(o) = parse(key, s);
      return true;
    } catch (const std::invalid_argument&) {
      return false;
    }
  };
  f.get_enum = [get](const TrainOptions& o) { return toString(get(const_cast<TrainOptions&>(o))); };
  return f;
}

/// Free text (a file path); written double-quoted by toYaml.
template <typename Getter>
Field stringField(const std::string& key, Getter get, std::string doc) {
  Field f{key, Kind::kString, 0, 0, false, {}, nullptr, std::move(doc)};
  f.ref = [get](TrainOptions& o) -> void* { return &get(o); };
  return f;
}

#define FCMNET_GET(sec, name)     \
  [](TrainOptions & o) -> auto& { \
    return o.sec.name;            \
  }

/// Every key, in file order.
const std::vector<Field>& fields();

}  // namespace fcmnet::train::option_table
