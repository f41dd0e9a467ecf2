// libFuzzer entry: ParseMatrixText on arbitrary bytes. A parsed matrix is written back with
// 17 significant digits (WriteMatrixText's format) and must read back bit for bit (NaN as
// NaN); InvalidArgument is the only accepted error.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>

#include "semvis/core/check.h"
#include "semvis/sfm/measurement_matrix.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  Eigen::MatrixXd matrix;
  try {
    matrix = semvis::ParseMatrixText(text, "fuzz.txt");
  } catch (const semvis::InvalidArgument&) {
    return 0;
  }
  if (matrix.rows() < 1 || matrix.cols() < 1) __builtin_trap();
  std::string written;
  char buffer[32];
  for (Eigen::Index i = 0; i < matrix.rows(); ++i) {
    for (Eigen::Index j = 0; j < matrix.cols(); ++j) {
      std::snprintf(buffer, sizeof(buffer), "%.17g", matrix(i, j));
      if (j) written += ' ';
      written += buffer;
    }
    written += '\n';
  }
  const Eigen::MatrixXd again = semvis::ParseMatrixText(written, "again.txt");
  if (again.rows() != matrix.rows() || again.cols() != matrix.cols()) __builtin_trap();
  for (Eigen::Index k = 0; k < matrix.size(); ++k) {
    const double a = matrix.data()[k], b = again.data()[k];
    if (!(a == b || (std::isnan(a) && std::isnan(b)))) __builtin_trap();
  }
  return 0;
}
