#include "core/util/json.h"

#include <gtest/gtest.h>

#include <functional>

#include "core/util/error.h"

namespace pleno {
namespace {

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// Every message names the file, the field path and what was expected.
TEST(JsonField, MessagesNameFileFieldAndExpectation) {
  const nlohmann::json doc = {{"keys", {{{"t", "x"}, {"n", 2.5}, {"b", 3}, {"v", {1, 2}}}}}, {"s", 1}};
  const JsonField root(doc, "a.json");
  const JsonField k = root.member("keys").element(0);
  EXPECT_EQ(k.field(), "keys[0]");
  EXPECT_EQ(error_of([&] { k.member("t").number(); }), "a.json: keys[0].t: expected a number, got \"x\"");
  EXPECT_EQ(error_of([&] { k.member("n").integer(1, 4); }), "a.json: keys[0].n: expected an integer in 1..4, got 2.5");
  EXPECT_EQ(error_of([&] { k.member("v").numbers(3); }), "a.json: keys[0].v: expected an array of 3 numbers, got [1,2]");
  EXPECT_EQ(error_of([&] { k.member("b").boolean(); }), "a.json: keys[0].b: expected true or false, got 3");
  EXPECT_TRUE(k.member("b").flag());
  EXPECT_EQ(error_of([&] { k.member("gone", "expected seconds"); }), "a.json: keys[0].gone: missing; expected seconds");
  EXPECT_EQ(error_of([&] { root.member("s").string(); }), "a.json: s: expected a string, got 1");
  EXPECT_EQ(error_of([&] { root.reject_unknown({"keys"}); }), "a.json: s: unknown field; expected one of: keys");
  EXPECT_EQ(k.member("n").number(0, 3), 2.5);
  EXPECT_FALSE(root.find("absent").has_value());
}

}  // namespace
}  // namespace pleno
