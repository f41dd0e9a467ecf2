// visp_rgbd_reference: reference poses for ViSP's castle sequence (mbt-depth/castel) from its
// depth images, which neither edge tracker sees (issue 12: castel ships no ground truth).
//
// ViSP's vpMbGenericTracker with its dense depth features (DEPTH_DENSE_TRACKER) on the depth
// camera alone fits the model's planes to the measured point cloud; with --with-edges the
// colour camera's edge features are added (two cameras, depth_M_color between them). Poses are
// written for the COLOUR camera (camera_from_model, metres), one JSON line per frame as
// visp_track_images writes them, so bench_visp_castel compares them with either tracker.
//
//   visp_rgbd_reference --dir castel/ --frames N --cao chateau.cao --init-pos chateau.0.pos
//       --depth-config chateau_depth.xml [--with-edges --color-config chateau.xml]
//       --depth-M-color depth_M_color.txt --distortion K1 K2 P1 P2 K3 -o POSES.jsonl
//
// Depth image files (depth_image_%04d.bin): uint32 height, uint32 width, then uint16 counts
// row by row, little-endian; metres = counts * --depth-scale (0.000124986647 for the SR300 of
// this sequence). Pixels are back-projected with the depth camera of --depth-config and the
// SR300's "inverse Brown-Conrady" model: the normalised ray (x, y) = ((u - u0)/px, (v - v0)/py)
// is corrected by the radial (K1, K2, K3) and tangential (P1, P2) terms, then scaled by depth.
// The coefficients are the device calibration that ViSP's own castle example uses. ViSP only,
// C++17.
#include <visp3/core/vpCameraParameters.h>
#include <visp3/core/vpColVector.h>
#include <visp3/core/vpHomogeneousMatrix.h>
#include <visp3/core/vpImage.h>
#include <visp3/core/vpPoseVector.h>
#include <visp3/io/vpImageIo.h>
#include <visp3/mbt/vpMbGenericTracker.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "visp_util.h"

namespace {

struct Args {
  std::string dir, cao, init_pos, depth_config, color_config, depth_m_color, output;
  int frames = 0;
  bool with_edges = false;
  double depth_scale = 0.000124986647;
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;
};

[[noreturn]] void Usage(const std::string& problem) {
  std::fprintf(stderr,
               "visp_rgbd_reference: %s\nusage: visp_rgbd_reference --dir DIR --frames N --cao MODEL.cao "
               "--init-pos FILE.pos --depth-config DEPTH.xml [--with-edges --color-config COLOR.xml] "
               "--depth-M-color FILE --distortion K1 K2 P1 P2 K3 [--depth-scale S] -o POSES.jsonl\n",
               problem.c_str());
  std::exit(2);
}

double Number(const char* text, const char* what) {
  double v = 0;
  if (!semvis::visp_bench::ParseFiniteNumber(text, &v)) Usage(std::string(what) + ": '" + text + "' is not a number");
  return v;
}

Args Parse(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string s = argv[i];
    auto value = [&]() {
      if (i + 1 >= argc) Usage(s + " needs a value");
      return std::string(argv[++i]);
    };
    if (s == "--dir") a.dir = value();
    else if (s == "--cao") a.cao = value();
    else if (s == "--init-pos") a.init_pos = value();
    else if (s == "--depth-config") a.depth_config = value();
    else if (s == "--color-config") a.color_config = value();
    else if (s == "--depth-M-color") a.depth_m_color = value();
    else if (s == "-o") a.output = value();
    else if (s == "--frames") a.frames = static_cast<int>(Number(value().c_str(), "--frames"));
    else if (s == "--depth-scale") a.depth_scale = Number(value().c_str(), "--depth-scale");
    else if (s == "--with-edges") a.with_edges = true;
    else if (s == "--distortion") {
      if (i + 5 >= argc) Usage("--distortion needs K1 K2 P1 P2 K3");
      a.k1 = Number(argv[++i], "K1");
      a.k2 = Number(argv[++i], "K2");
      a.p1 = Number(argv[++i], "P1");
      a.p2 = Number(argv[++i], "P2");
      a.k3 = Number(argv[++i], "K3");
    } else {
      Usage("unknown argument " + s);
    }
  }
  if (a.dir.empty() || a.cao.empty() || a.init_pos.empty() || a.depth_config.empty() || a.depth_m_color.empty() ||
      a.output.empty() || a.frames <= 0) {
    Usage("--dir, --frames, --cao, --init-pos, --depth-config, --depth-M-color and -o are required");
  }
  if (a.with_edges && a.color_config.empty()) Usage("--with-edges needs --color-config");
  if (!(a.depth_scale > 0)) Usage("--depth-scale must be positive");
  return a;
}

std::string Name(const std::string& dir, const char* pattern, int k) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), pattern, k);
  return dir + "/" + buf;
}

// Reads one depth file into a point cloud (depth camera frame, metres); false if unreadable.
bool ReadCloud(const std::string& path, const vpCameraParameters& cam, const Args& a, std::vector<vpColVector>* cloud,
               unsigned* width, unsigned* height) {
  std::ifstream in(path, std::ios::binary);
  std::uint32_t h = 0, w = 0;
  if (!in.read(reinterpret_cast<char*>(&h), 4) || !in.read(reinterpret_cast<char*>(&w), 4)) return false;
  if (h == 0 || w == 0 || h > 8192 || w > 8192) return false;
  std::vector<std::uint16_t> raw(static_cast<std::size_t>(w) * h);
  if (!in.read(reinterpret_cast<char*>(raw.data()), static_cast<std::streamsize>(raw.size() * 2))) return false;
  cloud->assign(raw.size(), vpColVector(3, 0.0));
  for (std::uint32_t v = 0; v < h; ++v) {
    for (std::uint32_t u = 0; u < w; ++u) {
      const double z = raw[v * w + u] * a.depth_scale;
      const double x = (u - cam.get_u0()) / cam.get_px(), y = (v - cam.get_v0()) / cam.get_py();
      const double r2 = x * x + y * y;
      const double radial = 1 + a.k1 * r2 + a.k2 * r2 * r2 + a.k3 * r2 * r2 * r2;
      vpColVector& p = (*cloud)[v * w + u];
      p[0] = z * (x * radial + 2 * a.p1 * x * y + a.p2 * (r2 + 2 * x * x));
      p[1] = z * (y * radial + 2 * a.p2 * x * y + a.p1 * (r2 + 2 * y * y));
      p[2] = z;
    }
  }
  *width = w;
  *height = h;
  return true;
}

vpHomogeneousMatrix ReadPos(const std::string& path) {
  std::ifstream in(path);
  double v[6];
  for (double& x : v) {
    if (!(in >> x)) throw std::runtime_error(path + ": expected 6 numbers (tx ty tz tux tuy tuz)");
  }
  return vpHomogeneousMatrix(vpPoseVector(v[0], v[1], v[2], v[3], v[4], v[5]));
}

int Run(const Args& a) {
  vpHomogeneousMatrix depth_M_color;
  {
    std::ifstream in(a.depth_m_color);
    if (!in.good()) Usage(a.depth_m_color + ": cannot open");
    depth_M_color.load(in);
  }
  const vpHomogeneousMatrix color_M_model0 = ReadPos(a.init_pos);
  vpImage<unsigned char> color, depth_view;
  vpImageIo::read(color, Name(a.dir, "image_%04d.pgm", 0));
  depth_view.resize(color.getHeight(), color.getWidth(), 0);

  std::vector<int> types;
  if (a.with_edges) types.push_back(vpMbGenericTracker::EDGE_TRACKER);
  types.push_back(vpMbGenericTracker::DEPTH_DENSE_TRACKER);
  vpMbGenericTracker tracker(types);
  // One camera is named "Camera"; two are "Camera1" (colour, the reference) and "Camera2".
  const std::string color_name = "Camera1", depth_name = a.with_edges ? "Camera2" : "Camera";
  vpCameraParameters depth_cam;
  semvis::visp_bench::WithoutStdout([&] {
    if (a.with_edges) {
      tracker.loadConfigFile(a.color_config, a.depth_config, false);
      tracker.loadModel(a.cao, a.cao);
      std::map<std::string, vpHomogeneousMatrix> transforms;
      transforms[color_name] = vpHomogeneousMatrix();
      transforms[depth_name] = depth_M_color;
      tracker.setCameraTransformationMatrix(transforms);
      vpCameraParameters c1;
      tracker.getCameraParameters(c1, depth_cam);
      std::map<std::string, const vpImage<unsigned char>*> images = {{color_name, &color}, {depth_name, &depth_view}};
      std::map<std::string, vpHomogeneousMatrix> poses = {{color_name, color_M_model0},
                                                          {depth_name, depth_M_color * color_M_model0}};
      tracker.initFromPose(images, poses);
    } else {
      tracker.loadConfigFile(a.depth_config, false);
      tracker.loadModel(a.cao);
      tracker.getCameraParameters(depth_cam);
      tracker.initFromPose(depth_view, depth_M_color * color_M_model0);
    }
  });
  const vpHomogeneousMatrix color_M_depth = depth_M_color.inverse();
  const std::string temp = a.output + ".tmp";
  std::ofstream out(temp, std::ios::trunc);
  if (!out.good()) Usage(temp + ": cannot open for writing");
  std::vector<vpColVector> cloud;
  unsigned w = 0, h = 0;
  int lost = 0;
  for (int k = 0; k < a.frames; ++k) {
    const std::string depth_file = Name(a.dir, "depth_image_%04d.bin", k);
    if (!ReadCloud(depth_file, depth_cam, a, &cloud, &w, &h)) Usage(depth_file + ": cannot read a depth image");
    if (a.with_edges) vpImageIo::read(color, Name(a.dir, "image_%04d.pgm", k));
    std::map<std::string, const vpImage<unsigned char>*> images;
    if (a.with_edges) images[color_name] = &color;
    std::map<std::string, const std::vector<vpColVector>*> clouds = {{depth_name, &cloud}};
    std::map<std::string, unsigned> widths = {{depth_name, w}}, heights = {{depth_name, h}};
    bool ok = true;
    std::string reason;
    try {
      tracker.track(images, clouds, widths, heights);
    } catch (const std::exception& e) {
      ok = false;
      reason = e.what();
      ++lost;
    }
    vpHomogeneousMatrix pose;
    tracker.getPose(pose);  // the reference camera's: colour with edges, depth without
    const vpHomogeneousMatrix c = a.with_edges ? pose : color_M_depth * pose;
    std::ostringstream o;
    o.precision(17);
    o << "{\"frame\":" << k << ",\"body\":0,\"rotation\":[";
    for (int r = 0; r < 3; ++r) o << (r ? ",[" : "[") << c[r][0] << "," << c[r][1] << "," << c[r][2] << "]";
    o << "],\"translation\":[" << c[0][3] << "," << c[1][3] << "," << c[2][3] << "],\"status\":\""
      << (ok ? "ok" : "lost") << "\"}\n";
    out << o.str();
    if (!ok) std::fprintf(stderr, "visp_rgbd_reference: frame %d: %s\n", k, reason.c_str());
  }
  out.close();
  if (!out.good() || std::rename(temp.c_str(), a.output.c_str()) != 0) {
    std::fprintf(stderr, "visp_rgbd_reference: %s: write failed\n", a.output.c_str());
    return 1;
  }
  std::printf("{\"frames\":%d,\"frames_lost\":%d,\"with_edges\":%s,\"output\":\"%s\"}\n", a.frames, lost,
              a.with_edges ? "true" : "false", a.output.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return Run(Parse(argc, argv));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "visp_rgbd_reference: %s\n", e.what());
    return 1;
  }
}
