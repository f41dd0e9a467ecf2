#include "semvis/serve/token.h"

#include <gtest/gtest.h>

namespace semvis {
namespace {

TEST(Token, RandomTokensAre32HexDigitsAndDiffer) {
  const std::string a = RandomToken(), b = RandomToken();
  ASSERT_EQ(a.size(), 32u);
  EXPECT_EQ(a.find_first_not_of("0123456789abcdef"), std::string::npos);
  EXPECT_NE(a, b);
}

TEST(Token, MatchesOnlyTheSameToken) {
  EXPECT_TRUE(TokenMatches("abc123", "abc123"));
  EXPECT_FALSE(TokenMatches("abc123", "abc124"));
  EXPECT_FALSE(TokenMatches("abc123", "abc12"));
  EXPECT_FALSE(TokenMatches("abc123", ""));
  EXPECT_FALSE(TokenMatches("", ""));  // no token configured: nothing matches
}

TEST(Token, FromHeaderQueryOrCookie) {
  EXPECT_EQ(RequestToken("Bearer t1", "t2", "semvis_token=t3"), "t1");
  EXPECT_EQ(RequestToken("", "t2", "semvis_token=t3"), "t2");
  EXPECT_EQ(RequestToken("Basic xyz", "", "a=1; semvis_token=t3; b=2"), "t3");
  EXPECT_EQ(RequestToken("", "", "a=1; b=2"), "");
  EXPECT_EQ(RequestToken("", "", "xsemvis_token=t3"), "");
}

TEST(Token, LoopbackAddresses) {
  EXPECT_TRUE(IsLoopbackAddress("127.0.0.1"));
  EXPECT_TRUE(IsLoopbackAddress("127.1.2.3"));
  EXPECT_TRUE(IsLoopbackAddress("::1"));
  EXPECT_TRUE(IsLoopbackAddress("localhost"));
  EXPECT_FALSE(IsLoopbackAddress("0.0.0.0"));
  EXPECT_FALSE(IsLoopbackAddress("192.168.1.5"));
  EXPECT_FALSE(IsLoopbackAddress("::"));
}

}  // namespace
}  // namespace semvis
