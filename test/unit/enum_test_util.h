#pragma once
// The round trip of an enum's words, shared by the tests of the model's enums (test_model_weights)
// and the training-only ones (test_train_options).
#include <gtest/gtest.h>

#include <initializer_list>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>

namespace fcmnet::test {

/// Every value of an enum is written as its word (toString, found by argument-dependent lookup)
/// and read back as itself by `parse`; any other word (unknown, empty, with a trailing space) is
/// refused naming `field`, the word and the words allowed (`allowed`, '|'-separated).
template <typename E>
void expectEnumWords(const std::string& field, E (*parse)(std::string_view, const std::string&),
                     std::initializer_list<std::pair<E, const char*>> words,
                     const std::string& allowed) {
  for (const auto& [e, word] : words) {
    EXPECT_EQ(toString(e), word);
    EXPECT_EQ(parse(field, toString(e)), e) << word;
  }
  for (const std::string& bad :
       {std::string("bogus"), std::string(), std::string(words.begin()->second) + " "}) {
    try {
      parse(field, bad);
      ADD_FAILURE() << "'" << bad << "' accepted";
    } catch (const std::invalid_argument& ex) {
      EXPECT_EQ(std::string(ex.what()), field + " = '" + bad + "': must be one of " + allowed);
    }
  }
}

}  // namespace fcmnet::test
