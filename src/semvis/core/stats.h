// Small statistics shared by the layers that report confidence intervals (track's force
// sensing, calib's lambda / d_o fit).
#pragma once

namespace semvis {

// Two-sided quantile of Student's t with `dof` >= 1 degrees of freedom: P(|T| <= q) = level,
// level in (0, 1). Exact closed-form CDF for integer dof, inverted by bisection. Throws
// InvalidArgument for a level outside (0, 1) or dof < 1.
double StudentTQuantile(double level, int dof);

}  // namespace semvis
