#include "semvis/core/check.h"

#include <gtest/gtest.h>

namespace semvis {
namespace {

TEST(Check, ThrowsInvalidArgumentWithLocationAndMessage) {
  try {
    const int x = -3;
    SEMVIS_CHECK(x > 0, "x must be positive, got " << x);
    FAIL() << "no throw";
  } catch (const InvalidArgument& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("semvis/core/check_test.cc:"), std::string::npos) << what;
    EXPECT_NE(what.find("x must be positive, got -3"), std::string::npos) << what;
  }
}

TEST(Check, PassingCheckDoesNotEvaluateMessage) {
  int evaluated = 0;
  auto side_effect = [&] { return ++evaluated; };
  SEMVIS_CHECK(true, "never " << side_effect());
  EXPECT_EQ(evaluated, 0);
}

TEST(Check, IoAndRuntimeErrorsDeriveFromStdExceptions) {
  EXPECT_THROW(SEMVIS_CHECK_IO(false, "f"), std::runtime_error);
  EXPECT_THROW(SEMVIS_CHECK_RUNTIME(false, "r"), std::runtime_error);
  EXPECT_THROW(SEMVIS_CHECK(false, "a"), std::invalid_argument);
}

}  // namespace
}  // namespace semvis
