// The simulated SEM as the bindings hold it (microscope.cc), shared with track.cc and live.cc.
#pragma once

#include <memory>
#include <mutex>

#include "convert.h"
#include "semvis/microscope/scan_faults.h"
#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"

namespace semvis::python {

// A SimulatedSem with the scenario it came from. `busy` guards the simulator while a scan runs
// without the GIL: a second thread's scan raises RuntimeError instead of racing.
// A scenario with faults (its "faults" block) scans through a FaultInjectingController, as
// `semvis live` does; controller() is what scans and live sessions use.
struct PySimulatedSem {
  Scenario scenario;
  std::unique_ptr<SimulatedSem> sem;
  std::unique_ptr<FaultInjectingController> faults;  // null without faults
  std::mutex busy;
  ScanController& controller() { return faults ? static_cast<ScanController&>(*faults) : *sem; }
};

// Row times of a scan (one per image row, NaN where no line scanned it): each row's line's
// middle pixel time, as the live session gives the tracker.
std::vector<double> ScanRowTimes(const ScanResult& scan);

}  // namespace semvis::python
