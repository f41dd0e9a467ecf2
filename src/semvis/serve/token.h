// The access token of a server bound to a non-loopback address: 128 random bits as 32 hex
// digits, printed at start and required on every request (server.h).
#pragma once

#include <string>
#include <string_view>

namespace semvis {

// From std::random_device (the kernel's generator on Linux).
std::string RandomToken();

// True when `given` equals `expected`, in time that does not depend on where they differ.
// An empty `expected` never matches.
bool TokenMatches(std::string_view expected, std::string_view given);

// The token of a request, from "Authorization: Bearer T", else the query's "token", else the
// cookie `semvis_token` (the `Cookie` header's value); empty when none.
std::string RequestToken(std::string_view authorization, std::string_view query_token, std::string_view cookie);

// Loopback addresses (127.0.0.0/8, ::1, "localhost") need no token.
bool IsLoopbackAddress(std::string_view address);

}  // namespace semvis
