// Shared command-line plumbing: parsing with CLI11 and the exit-code contract
// (0 success, 2 bad input or usage, 1 failure at run time).
#pragma once

#include <CLI/CLI.hpp>
#include <optional>
#include <string>

namespace semvis::apps {

constexpr int kExitOk = 0;
constexpr int kExitFailure = 1;
constexpr int kExitUsage = 2;

// Parses; on --help prints help and returns kExitOk, on a usage error prints one line
// "semvis NAME: problem" plus a hint and returns kExitUsage; nullopt means go on.
std::optional<int> Parse(CLI::App& app, int argc, char** argv);

}  // namespace semvis::apps
