#include "semvis/serve/token.h"

#include <cstdio>
#include <random>

namespace semvis {

std::string RandomToken() {
  std::random_device device;
  std::string token;
  for (int i = 0; i < 4; ++i) {
    char hex[9];
    std::snprintf(hex, sizeof(hex), "%08x", static_cast<unsigned>(device()));
    token += hex;
  }
  return token;
}

bool TokenMatches(std::string_view expected, std::string_view given) {
  if (expected.empty() || given.size() != expected.size()) return false;
  unsigned char diff = 0;
  for (std::size_t i = 0; i < expected.size(); ++i) diff |= static_cast<unsigned char>(expected[i] ^ given[i]);
  return diff == 0;
}

std::string RequestToken(std::string_view authorization, std::string_view query_token, std::string_view cookie) {
  constexpr std::string_view kBearer = "Bearer ";
  if (authorization.substr(0, kBearer.size()) == kBearer) return std::string(authorization.substr(kBearer.size()));
  if (!query_token.empty()) return std::string(query_token);
  // Cookie: "a=1; semvis_token=T; b=2".
  constexpr std::string_view kName = "semvis_token=";
  std::size_t start = 0;
  while (start < cookie.size()) {
    while (start < cookie.size() && (cookie[start] == ' ' || cookie[start] == ';')) ++start;
    const std::size_t end = std::min(cookie.find(';', start), cookie.size());
    const std::string_view item = cookie.substr(start, end - start);
    if (item.substr(0, kName.size()) == kName) return std::string(item.substr(kName.size()));
    start = end;
  }
  return {};
}

bool IsLoopbackAddress(std::string_view address) {
  return address == "localhost" || address == "::1" || address.substr(0, 4) == "127.";
}

}  // namespace semvis
