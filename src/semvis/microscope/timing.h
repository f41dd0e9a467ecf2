// Scan timing model of a serial-scanning SEM (thesis sec. 4.6, Table 4.1; app. A.1).
//
//   duration = request_overhead + sum over regions r of
//              (region_settle + height_r * (width_r * dwell_r + line_flyback))
//
// in seconds. With all three overheads zero this is pixels * dwell, which is exactly how the
// thesis's Table 4.1 was computed (500 x 500 px at 500 ns -> 0.125 s -> 8 Hz).
//
// Default overheads (DefaultCapabilities). The thesis gives none; these are typical values of
// analogue scan generators on Zeiss/LEO columns, not measurements of the DSM 962:
//  - line flyback 50 us: the line-return time of the scan coils (their L/R time constant plus
//    the generator's blanking), tens of microseconds on Zeiss columns;
//  - region settle 100 us: a beam jump to a new region needs a few coil time constants before
//    the deflection is stable;
//  - request overhead 1 ms: one USB 2.0 command round trip to the scan controller (DISS 5 is
//    driven over USB; sec. 4.8 blames the missed 25 Hz target on "communication overhead").
// Dwell: 100 ns .. 100 us in 50 ns steps, a 2^14 x 2^14 field and 64 regions per request,
// after the DISS 5 of app. A.1 (the dwell range of the table, 250 .. 4000 ns, lies inside).
#pragma once

#include <vector>

#include "semvis/microscope/scan.h"

namespace semvis {

// The Zeiss DSM 962 + DISS 5 model described above.
ScanCapabilities DefaultCapabilities();

// DefaultCapabilities() with flyback, settle and request overhead set to zero: Table 4.1.
ScanCapabilities ZeroOverheadCapabilities();

// Nearest allowed dwell; a dwell within 1e-9 (relative) of an allowed one is returned
// unchanged, so that exact table values do not pick up rounding noise. Ties go to the longer
// dwell; values outside the range clamp to it. Precondition: capabilities.Check().
double QuantizeDwell(double dwell_s, const ScanCapabilities& capabilities);
bool IsAllowedDwell(double dwell_s, const ScanCapabilities& capabilities);

// The timing model above, with each region's dwell quantized first. Precondition: every
// region has width, height >= 0 and dwell_s > 0 (ScanController::CheckRequest).
double ScanDuration(const ScanRequest& request, const ScanCapabilities& capabilities);

// The time stamp of every line of the request in scan order, for a request that starts at
// `start_s` (the request overhead comes first). Lines of region r start at
//   t_r + k * (width_r * dwell_r + flyback),  t_r = start of region r + settle.
std::vector<ScanLine> ScheduleLines(const ScanRequest& request,
                                    const ScanCapabilities& capabilities, double start_s);

}  // namespace semvis
