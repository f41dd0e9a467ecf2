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

TEST(Check, WithoutLocationStripsOnlyOurPrefix) {
  EXPECT_STREQ(WithoutLocation("semvis/sfm/surface_mesh.cc:73: surface mesh: too few points"),
               "surface mesh: too few points");
  EXPECT_STREQ(WithoutLocation("semvis/core/image.h:12: empty image"), "empty image");
  EXPECT_STREQ(WithoutLocation("frame.tif: cannot open"), "frame.tif: cannot open");
  EXPECT_STREQ(WithoutLocation("semvis/no location here"), "semvis/no location here");
  try {
    SEMVIS_CHECK(false, "x.json: bad");
  } catch (const InvalidArgument& e) {
    EXPECT_STREQ(WithoutLocation(e.what()), "x.json: bad");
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
