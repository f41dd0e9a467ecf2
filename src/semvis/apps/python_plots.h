// The figures of `semvis plot`, `semvis force` and the reconstruction report, drawn by
// matplotlib through python/semvis/plots.py (run as a child process, posix_spawn, no shell):
//
//   PYTHON PLOTS_PY --kind KIND INPUT... [EXTRA...] -o OUTPUT.png
//
// PYTHON is $SEMVIS_PYTHON, else /usr/bin/python3; PLOTS_PY is $SEMVIS_PLOTS_PY, else the source
// tree's python/semvis/plots.py (SEMVIS_PLOTS_PY, set by CMake). When either is missing, matplotlib
// or numpy is not installed (plots.py exits 3), the script rejects the input or fails, or it
// runs over `timeout_s`, the caller gets false and one warning line is logged (the script's own
// line of stderr where it gave one): the caller then draws its plain raster figure, so
// the command line works without Python. The output is written atomically by plots.py.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace semvis::apps {

struct PythonPlotRequest {
  std::string kind;                          // plots.py --kind
  std::vector<std::filesystem::path> inputs;
  std::vector<std::string> extra_args;       // e.g. {"--truth", "ground_truth.jsonl"}
  std::filesystem::path output;              // PNG
  std::string name;                          // the figure in the warning; empty: `output`
  double timeout_s = 120.0;                  // the child is killed after this ($SEMVIS_PLOTS_TIMEOUT_S)
};

// True when plots.py drew `output`; false (with a warning logged) when the caller should fall back.
bool DrawWithPython(const PythonPlotRequest& request);

// What a child process did: exit code (-1: not started or killed), its stderr, and why it
// failed to start or was killed ("" otherwise).
struct ProcessResult {
  int exit_code = -1;
  std::string stderr_text;
  std::string problem;
};

// Runs argv[0] (a path, not searched on PATH) with argv, stdin and stdout on /dev/null and stderr
// captured; kills it (SIGKILL) after timeout_s.
ProcessResult RunProcess(const std::vector<std::string>& argv, double timeout_s);

}  // namespace semvis::apps
