// `semvis factorize --measurements M.txt --mask W.txt --rank R [--affine] -o OUT.json`:
// min ||W .* (M - A B^T)||_F^2 on a raw measurement matrix (thesis eq. 5.6): batch start
// (Tomasi-Kanade or Camera Basis Constraints), VarPro Levenberg-Marquardt refinement, optional
// restarts. Prints one JSON line {rms, iterations, converged, rows, cols, observed}; writes A, B
// and the residuals (null where the mask is 0) to OUT.json atomically.
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <ostream>
#include <string>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/paths.h"
#include "semvis/sfm/factorization.h"
#include "semvis/sfm/measurement_matrix.h"

namespace semvis::apps {
namespace {

nlohmann::json RowsToJson(const Eigen::MatrixXd& matrix) {
  nlohmann::json rows = nlohmann::json::array();
  for (Eigen::Index i = 0; i < matrix.rows(); ++i) {
    nlohmann::json row = nlohmann::json::array();
    for (Eigen::Index j = 0; j < matrix.cols(); ++j) row.push_back(matrix(i, j));
    rows.push_back(std::move(row));
  }
  return rows;
}

}  // namespace

int RunFactorize(int argc, char** argv) {
  CLI::App app(
      "Missing-data matrix factorization min ||W .* (M - A B^T)||^2: CBC or Tomasi-Kanade start, "
      "variable-projection Levenberg-Marquardt refinement. Prints one JSON line; OUT.json holds "
      "A (rows x R), B (cols x R) and the residuals M - A B^T (null where the mask is 0).",
      "semvis factorize");
  std::string m_path, w_path, out_path;
  FactorizationOptions options;
  options.affine = false;
  app.add_option("--measurements", m_path,
                 "M: whitespace-separated text, one matrix row per line (two rows per frame)")
      ->required();
  app.add_option("--mask", w_path, "W: 0/1 of the same shape; entries of M under a 0 are ignored")
      ->required();
  app.add_option("--rank", options.rank, "R, the number of columns of A and B")->required();
  app.add_flag("--affine", options.affine,
               "fix the last column of B to ones (A's last column is the translation)");
  app.add_option("--restarts", options.restarts, "extra starts (perturbed and random), 0 .. 1000")
      ->check(CLI::Range(0, 1000))
      ->capture_default_str();
  app.add_option("--seed", options.seed, "seed for the restarts")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--max-iterations", options.max_iterations, "LM iterations per start")
      ->capture_default_str();
  app.add_option("--tolerance", options.tolerance, "relative cost decrease at which to stop")
      ->capture_default_str();
  app.add_option("-o,--output", out_path, "OUT.json with A, B and the residuals")->required();
  if (const auto exit_code = Parse(app, argc, argv)) return *exit_code;
  CheckOutputFile(out_path);

  SEMVIS_CHECK(options.Check(), "invalid options: need --rank >= " << (options.affine ? 2 : 1)
                                    << ", --restarts >= 0, --max-iterations >= 0, --tolerance >= 0"
                                    << " (got rank " << options.rank << ")");
  const MeasurementMatrix data =
      ReadMeasurementMatrix(m_path, w_path, /*require_frame_pairs=*/false);
  // The factors are determined only where every row and column has rank observed entries.
  for (Eigen::Index i = 0; i < data.w.rows(); ++i) {
    SEMVIS_CHECK(data.w.row(i).sum() >= options.rank,
                 w_path << ": row " << i + 1 << " observes " << data.w.row(i).sum()
                        << " entries, fewer than --rank " << options.rank);
  }
  for (Eigen::Index j = 0; j < data.w.cols(); ++j) {
    SEMVIS_CHECK(data.w.col(j).sum() >= options.rank,
                 w_path << ": column " << j + 1 << " observes " << data.w.col(j).sum()
                        << " entries, fewer than --rank " << options.rank);
  }
  SEMVIS_CHECK(options.rank <= data.Rows() && options.rank <= data.Cols(),
               "--rank " << options.rank << " exceeds the " << data.Rows() << " x " << data.Cols()
                         << " matrix in " << m_path);
  const FactorizationResult result = Factorize(data, options);
  SEMVIS_CHECK_RUNTIME(std::isfinite(result.rms), "factorization diverged: " << result.message);

  nlohmann::json residuals = nlohmann::json::array();
  for (int i = 0; i < data.Rows(); ++i) {
    nlohmann::json row = nlohmann::json::array();
    for (int j = 0; j < data.Cols(); ++j) {
      if (data.w(i, j) == 0.0) {
        row.push_back(nullptr);
      } else {
        row.push_back(data.m(i, j) - result.a.row(i).dot(result.b.row(j)));
      }
    }
    residuals.push_back(std::move(row));
  }
  const nlohmann::ordered_json summary = {{"rms", result.rms},
                                  {"iterations", result.iterations},
                                  {"converged", result.converged},
                                  {"rows", data.Rows()},
                                  {"cols", data.Cols()},
                                  {"observed", data.Observed()}};
  nlohmann::ordered_json out = summary;
  out["rank"] = options.rank;
  out["affine"] = options.affine;
  out["total_iterations"] = result.total_iterations;
  out["start_rms"] = result.start_rms;
  out["best_start"] = result.best_start;
  out["message"] = result.message;
  out["measurements"] = m_path;
  out["mask"] = w_path;
  out["a"] = RowsToJson(result.a);
  out["b"] = RowsToJson(result.b);
  out["residuals"] = std::move(residuals);
  WriteFileAtomic(out_path, [&](std::ostream& stream) { stream << out.dump() << '\n'; });
  std::printf("%s\n", summary.dump().c_str());
  return kExitOk;
}

}  // namespace semvis::apps
