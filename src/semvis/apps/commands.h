// Subcommands of the `semvis` executable. Each RunX parses its own arguments (argv[0] is
// the subcommand name) and calls the library; it returns the process exit code.
#pragma once

namespace semvis::apps {

int RunCamera(int argc, char** argv);
int RunScanTime(int argc, char** argv);
int RunInfo(int argc, char** argv);
int RunModel(int argc, char** argv);
int RunMeshInfo(int argc, char** argv);
int RunSimulate(int argc, char** argv);
int RunTrack(int argc, char** argv);
int RunLive(int argc, char** argv);
int RunServe(int argc, char** argv);
int RunPlot(int argc, char** argv);
int RunForce(int argc, char** argv);
int RunFactorize(int argc, char** argv);
int RunReconstruct(int argc, char** argv);
int RunDense(int argc, char** argv);
int RunCalibrate(int argc, char** argv);
int RunDrift(int argc, char** argv);
int RunOpticsFit(int argc, char** argv);
int RunProfile(int argc, char** argv);

}  // namespace semvis::apps
