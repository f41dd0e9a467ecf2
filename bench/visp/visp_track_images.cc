// visp_track_images: ViSP's vpMbGenericTracker (edge features only) on image files, as a user
// of ViSP would run it, for the whole-process timing and the pose comparison against
// `semvis track` on real video (issue 12, "Defaults on data we did not make", "Speed").
//
// ViSP only (C++17: ViSP 3.5's headers do not compile as C++20). Everything a ViSP program
// needs is inside the timed process: it reads each image with vpImageIo, tracks it, and writes
// one JSON line per frame, as `semvis track` does.
//
//   visp_track_images --cao MODEL.cao --camera PX PY U0 V0 [--config SETTINGS.xml]
//                     --init-pos FILE.pos -o POSES.jsonl IMAGE...
//
// Without --config the tracker runs at ViSP's library defaults (only the camera is set); with
// it, ViSP's own loadConfigFile applies the XML (moving-edge settings, face angles, clipping,
// and the camera in it). --init-pos is ViSP's pose file: tx ty tz (m) and theta-u (rad), one
// value per line, read by ViSP's initFromPose. Output lines: {"frame", "body": 0, "rotation"
// (3x3 rows), "translation" (m), "status": "ok" | "lost", "reason" (the exception), "features",
// "track_ms"}; camera_from_model as in semvis. A frame on which ViSP throws is "lost", and the
// tracker is re-initialised at its last pose, as a user would. The summary on stdout is one
// JSON object with ViSP's effective settings. Exit 2 for bad arguments or unreadable input,
// 1 for failures while tracking.
#include <visp3/core/vpCameraParameters.h>
#include <visp3/core/vpException.h>
#include <visp3/core/vpHomogeneousMatrix.h>
#include <visp3/core/vpImage.h>
#include <visp3/core/vpMath.h>
#include <visp3/io/vpImageIo.h>
#include <visp3/mbt/vpMbGenericTracker.h>
#include <visp3/me/vpMe.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "visp_util.h"

namespace {

struct Args {
  std::string cao, config, init_pos, output;
  double px = 0, py = 0, u0 = 0, v0 = 0;
  bool have_camera = false;
  std::vector<std::string> images;
};

[[noreturn]] void Usage(const std::string& problem) {
  std::fprintf(stderr, "visp_track_images: %s\nusage: visp_track_images --cao MODEL.cao --camera PX PY U0 V0 "
               "[--config SETTINGS.xml] --init-pos FILE.pos -o POSES.jsonl IMAGE...\n", problem.c_str());
  std::exit(2);
}

double ParseNumber(const char* text, const char* what) {
  double v = 0;
  if (!semvis::visp_bench::ParseFiniteNumber(text, &v)) Usage(std::string(what) + ": '" + text + "' is not a number");
  return v;
}

Args Parse(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string s = argv[i];
    auto value = [&](const char* name) {
      if (i + 1 >= argc) Usage(std::string(name) + " needs a value");
      return std::string(argv[++i]);
    };
    if (s == "--cao") {
      a.cao = value("--cao");
    } else if (s == "--config") {
      a.config = value("--config");
    } else if (s == "--init-pos") {
      a.init_pos = value("--init-pos");
    } else if (s == "-o" || s == "--output") {
      a.output = value("-o");
    } else if (s == "--camera") {
      if (i + 4 >= argc) Usage("--camera needs PX PY U0 V0");
      a.px = ParseNumber(argv[++i], "--camera PX");
      a.py = ParseNumber(argv[++i], "--camera PY");
      a.u0 = ParseNumber(argv[++i], "--camera U0");
      a.v0 = ParseNumber(argv[++i], "--camera V0");
      if (!(a.px > 0 && a.py > 0)) Usage("--camera: PX and PY must be positive");
      a.have_camera = true;
    } else if (s == "-h" || s == "--help") {
      Usage("help");
    } else if (!s.empty() && s[0] == '-') {
      Usage("unknown option " + s);
    } else {
      a.images.push_back(s);
    }
  }
  if (a.cao.empty()) Usage("--cao is required");
  if (a.init_pos.empty()) Usage("--init-pos is required");
  if (a.output.empty()) Usage("-o is required");
  if (!a.have_camera && a.config.empty()) Usage("give --camera or --config");
  if (a.images.empty()) Usage("no images");
  return a;
}

std::string Escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      out += ' ';
    } else {
      out += c;
    }
  }
  return out;
}

std::string PoseLine(int frame, const vpHomogeneousMatrix& h, bool ok, const std::string& reason, unsigned features,
                     double ms) {
  std::ostringstream o;
  o.precision(17);
  o << "{\"frame\":" << frame << ",\"body\":0,\"rotation\":[";
  for (int r = 0; r < 3; ++r) {
    o << (r ? ",[" : "[") << h[r][0] << "," << h[r][1] << "," << h[r][2] << "]";
  }
  o << "],\"translation\":[" << h[0][3] << "," << h[1][3] << "," << h[2][3] << "],\"status\":\""
    << (ok ? "ok" : "lost") << "\"";
  if (!ok) o << ",\"reason\":\"" << Escape(reason) << "\"";
  o << ",\"features\":" << features << ",\"track_ms\":" << ms << "}\n";
  return o.str();
}

int Run(const Args& a) {
  vpImage<unsigned char> image;
  try {
    vpImageIo::read(image, a.images[0]);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "visp_track_images: %s: cannot read: %s\n", a.images[0].c_str(), e.what());
    return 2;
  }
  vpMbGenericTracker tracker(1, vpMbGenericTracker::EDGE_TRACKER);
  try {
    semvis::visp_bench::WithoutStdout([&] {
      if (!a.config.empty()) tracker.loadConfigFile(a.config, false);
      if (a.have_camera) {
        vpCameraParameters cam;
        cam.initPersProjWithoutDistortion(a.px, a.py, a.u0, a.v0);
        tracker.setCameraParameters(cam);
      }
      tracker.setDisplayFeatures(false);
      tracker.loadModel(a.cao);
      tracker.initFromPose(image, a.init_pos);
    });
  } catch (const std::exception& e) {
    std::fprintf(stderr, "visp_track_images: %s / %s: %s\n", a.cao.c_str(), a.init_pos.c_str(), e.what());
    return 2;
  }
  const std::string temp = a.output + ".tmp";
  std::ofstream out(temp, std::ios::trunc);
  if (!out.good()) {
    std::fprintf(stderr, "visp_track_images: %s: cannot open for writing\n", temp.c_str());
    return 2;
  }
  int lost = 0, first_lost = -1;
  double track_ms = 0;
  vpHomogeneousMatrix pose;
  tracker.getPose(pose);
  for (std::size_t f = 0; f < a.images.size(); ++f) {
    if (f > 0) {
      try {
        vpImageIo::read(image, a.images[f]);
      } catch (const std::exception& e) {
        std::fprintf(stderr, "visp_track_images: %s: cannot read: %s\n", a.images[f].c_str(), e.what());
        std::remove(temp.c_str());
        return 2;
      }
    }
    std::string reason;
    const auto t0 = std::chrono::steady_clock::now();
    bool ok = true;
    try {
      tracker.track(image);
      tracker.getPose(pose);
    } catch (const std::exception& e) {
      ok = false;
      reason = e.what();
      try {
        tracker.initFromPose(image, pose);
      } catch (const std::exception&) {
      }
    }
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    track_ms += ms;
    if (!ok) {
      ++lost;
      if (first_lost < 0) first_lost = static_cast<int>(f);
    }
    out << PoseLine(static_cast<int>(f), pose, ok, reason, tracker.getNbFeaturesEdge(), ms);
  }
  out.close();
  if (!out.good() || std::rename(temp.c_str(), a.output.c_str()) != 0) {
    std::fprintf(stderr, "visp_track_images: %s: write failed\n", a.output.c_str());
    return 1;
  }
  const vpMe me = tracker.getMovingEdge();
  vpCameraParameters cam;
  tracker.getCameraParameters(cam);
  std::printf("{\"frames\":%zu,\"frames_lost\":%d,\"first_lost\":%d,\"track_ms\":%.3f,\"output\":\"%s\","
              "\"settings\":{\"config\":\"%s\",\"px\":%.6f,\"py\":%.6f,\"u0\":%.6f,\"v0\":%.6f,\"me_range\":%u,"
              "\"me_sample_step\":%.3f,\"me_threshold\":%.1f,\"me_mu1\":%.3f,\"me_mu2\":%.3f,\"me_mask_size\":%u,"
              "\"me_mask_number\":%u,\"me_strip\":%d,\"angle_appear_deg\":%.2f,\"angle_disappear_deg\":%.2f,"
              "\"good_moving_edges_ratio\":%.3f,\"lambda\":%.3f,\"max_iter\":%u}}\n",
              a.images.size(), lost, first_lost, track_ms, Escape(a.output).c_str(), Escape(a.config).c_str(),
              cam.get_px(), cam.get_py(), cam.get_u0(), cam.get_v0(), me.getRange(), me.getSampleStep(),
              me.getThreshold(), me.getMu1(), me.getMu2(), me.getMaskSize(), me.getMaskNumber(), me.getStrip(),
              vpMath::deg(tracker.getAngleAppear()), vpMath::deg(tracker.getAngleDisappear()),
              tracker.getGoodMovingEdgesRatioThreshold(), tracker.getLambda(), tracker.getMaxIter());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return Run(Parse(argc, argv));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "visp_track_images: %s\n", e.what());
    return 1;
  }
}
