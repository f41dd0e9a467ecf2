#include "semvis/apps/cli.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace semvis::apps {
namespace {

// True for text that is wholly a number, and not a finite one.
bool NotFinite(const std::string& text) {
  const char* begin = text.c_str();
  char* end = nullptr;
  const double x = std::strtod(begin, &end);  // overflow (1e999) gives inf
  if (end == begin || *end != '\0') return false;
  return !std::isfinite(x);
}

}  // namespace

std::optional<int> Parse(CLI::App& app, int argc, char** argv) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    std::fputs(app.help().c_str(), stdout);
    return kExitOk;
  } catch (const CLI::CallForAllHelp&) {
    std::fputs(app.help("", CLI::AppFormatMode::All).c_str(), stdout);
    return kExitOk;
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "%s: %s (see '%s --help')\n", app.get_name().c_str(), e.what(),
                 app.get_name().c_str());
    return kExitUsage;
  }
  // NaN passes every `x > 0` range check and inf passes `x >= 0`: no option value may spell a
  // number that is not finite (nan, inf, 1e999), whatever the option's own checks.
  for (const CLI::Option* option : app.get_options()) {
    if (option->get_positional()) continue;
    for (const std::string& value : option->results()) {
      if (!NotFinite(value)) continue;
      std::fprintf(stderr, "%s: %s: '%s' is not a finite number\n", app.get_name().c_str(),
                   option->get_name().c_str(), value.c_str());
      return kExitUsage;
    }
  }
  return std::nullopt;
}

}  // namespace semvis::apps
