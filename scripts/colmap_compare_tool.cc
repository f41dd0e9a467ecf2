// Helper of scripts/colmap_compare.sh, built by that script only (g++, Eigen, nlohmann-json,
// OpenCV imgcodecs; no semvis library).
//
//   colmap_compare_tool png IN OUT          16- or 8-bit grey image -> 8-bit PNG, stretched
//                                           between the 0.5 and 99.5 percentiles
//   colmap_compare_tool compare TRUTH.jsonl [--colmap IMAGES.txt CAMERAS.txt]
//                                           [--ours CAMERAS.json] --label NAME
//
// `compare` prints one markdown table row per method: registered frames, and the error of the
// relative rotation between consecutive registered frames, R_f R_{f-1}^T (camera_from_world),
// against the truth (camera_from_model of ground_truth.jsonl): mean and max of the full error
// angle |Log(R_est R_true^T)| and of the error of the rotation angle alone. Affine cameras
// leave a depth-reversal (Necker) ambiguity, R -> D R D with D = diag(1, 1, -1); the full error
// uses the better of the two for the whole series. COLMAP's images.txt holds world-to-camera
// quaternions (QW QX QY QZ); its focal length (first camera parameter) is printed too.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

constexpr double kDeg = 180.0 / 3.14159265358979323846;

// Frame index -> camera_from_world rotation.
using Series = std::map<int, Eigen::Matrix3d>;

[[noreturn]] void Fail(const std::string& what) { throw std::runtime_error(what); }

std::ifstream Open(const std::string& path) {
  std::ifstream in(path);
  if (!in) Fail(path + ": cannot read");
  return in;
}

Eigen::Matrix3d RotationFromJson(const nlohmann::json& rows, const std::string& where) {
  if (!rows.is_array() || rows.size() != 3) Fail(where + ": rotation is not 3 rows");
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) r(i, j) = rows.at(i).at(j).get<double>();
  }
  return r;
}

// ground_truth.jsonl: one object per frame and body, {"frame": k, ..., "pose": {"rotation"}}.
Series ReadTruth(const std::string& path) {
  std::ifstream in = Open(path);
  Series truth;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const nlohmann::json j = nlohmann::json::parse(line);
    const int frame = j.at("frame").get<int>();
    if (truth.count(frame)) continue;  // first body only
    truth[frame] =
        RotationFromJson(j.at("pose").at("rotation"), path + ":" + std::to_string(number));
  }
  if (truth.empty()) Fail(path + ": no frames");
  return truth;
}

// The frame number in a file name: the last run of digits ("frame_0012.png" -> 12).
int FrameOfName(const std::string& name) {
  const std::size_t slash = name.find_last_of('/');
  const std::string base = slash == std::string::npos ? name : name.substr(slash + 1);
  const std::size_t end = base.find_last_of("0123456789");
  if (end == std::string::npos) Fail(name + ": no frame number in the file name");
  std::size_t begin = end;
  while (begin > 0 && std::isdigit(static_cast<unsigned char>(base[begin - 1]))) --begin;
  return std::stoi(base.substr(begin, end - begin + 1));
}

Series ReadColmap(const std::string& images_txt) {
  std::ifstream in = Open(images_txt);
  Series series;
  std::string line;
  bool points_line = false;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (points_line) {  // every image line is followed by its 2D points line
      points_line = false;
      continue;
    }
    std::istringstream fields(line);
    long id = 0, camera = 0;
    double qw, qx, qy, qz, tx, ty, tz;
    std::string name;
    if (!(fields >> id >> qw >> qx >> qy >> qz >> tx >> ty >> tz >> camera >> name)) {
      Fail(images_txt + ": bad image line '" + line + "'");
    }
    series[FrameOfName(name)] = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
    points_line = true;
  }
  return series;
}

std::string ColmapFocal(const std::string& cameras_txt) {
  std::ifstream in = Open(cameras_txt);
  std::string line, out;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::string id, model;
    int width = 0, height = 0;
    double f = 0;
    fields >> id >> model >> width >> height >> f;
    char text[160];
    std::snprintf(text, sizeof(text), "%s%s f = %.0f px (%.1f image widths)",
                  out.empty() ? "" : "; ", model.c_str(), f, width > 0 ? f / width : 0.0);
    out += text;
  }
  return out;
}

Series ReadOurs(const std::string& cameras_json) {
  std::ifstream in = Open(cameras_json);
  const nlohmann::json j = nlohmann::json::parse(in);
  Series series;
  for (const nlohmann::json& frame : j.at("frames")) {
    const int index = frame.contains("file") ? FrameOfName(frame.at("file").get<std::string>())
                                             : frame.at("image").get<int>();
    series[index] = RotationFromJson(frame.at("rotation"), cameras_json);
  }
  return series;
}

double AngleOf(const Eigen::Matrix3d& r) { return Eigen::AngleAxisd(r).angle(); }

struct Errors {
  int pairs = 0;
  double full_mean = 0, full_max = 0, angle_mean = 0, angle_max = 0;
};

Errors Compare(const Series& truth, const Series& est) {
  const Eigen::Matrix3d mirror = Eigen::Vector3d(1, 1, -1).asDiagonal();
  Errors best;
  for (int flip = 0; flip < 2; ++flip) {
    Errors e;
    for (auto it = est.begin(); it != est.end(); ++it) {
      const auto next = std::next(it);
      if (next == est.end()) break;
      if (next->first != it->first + 1) continue;  // consecutive registered frames only
      if (!truth.count(it->first) || !truth.count(next->first)) continue;
      Eigen::Matrix3d r0 = it->second, r1 = next->second;
      if (flip) {
        r0 = mirror * r0 * mirror;
        r1 = mirror * r1 * mirror;
      }
      const Eigen::Matrix3d rel = r1 * r0.transpose();
      const Eigen::Matrix3d rel_true = truth.at(next->first) * truth.at(it->first).transpose();
      const double full = AngleOf(rel * rel_true.transpose()) * kDeg;
      const double angle = std::abs(AngleOf(rel) - AngleOf(rel_true)) * kDeg;
      ++e.pairs;
      e.full_mean += full;
      e.full_max = std::max(e.full_max, full);
      e.angle_mean += angle;
      e.angle_max = std::max(e.angle_max, angle);
    }
    if (e.pairs) {
      e.full_mean /= e.pairs;
      e.angle_mean /= e.pairs;
    }
    if (flip == 0 || e.full_mean < best.full_mean) best = e;
  }
  return best;
}

void PrintRow(const std::string& label, const std::string& method, const Series& truth,
              const Series& est, const std::string& note) {
  const Errors e = Compare(truth, est);
  std::printf("| %s | %s | %zu / %zu | %d | %.3f | %.3f | %.3f | %.3f | %s |\n", label.c_str(),
              method.c_str(), est.size(), truth.size(), e.pairs, e.full_mean, e.full_max,
              e.angle_mean, e.angle_max, note.c_str());
}

int Png(const std::string& in_path, const std::string& out_path) {
  const cv::Mat image = cv::imread(in_path, cv::IMREAD_ANYDEPTH | cv::IMREAD_GRAYSCALE);
  if (image.empty()) Fail(in_path + ": cannot read the image");
  cv::Mat values;
  image.convertTo(values, CV_64F);
  std::vector<double> sorted(values.begin<double>(), values.end<double>());
  const auto at = [&](double p) {
    const auto k = static_cast<std::size_t>(p / 100.0 * (sorted.size() - 1) + 0.5);
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(k),
                     sorted.end());
    return sorted[k];
  };
  const double lo = at(0.5);
  const double hi = std::max(at(99.5), lo + 1.0);
  cv::Mat out;
  values.convertTo(out, CV_8U, 255.0 / (hi - lo), -lo * 255.0 / (hi - lo));
  if (!cv::imwrite(out_path, out)) Fail(out_path + ": cannot write");
  return 0;
}

int Main(const std::vector<std::string>& args) {
  if (args.size() == 3 && args[0] == "png") return Png(args[1], args[2]);
  if (args.size() < 2 || args[0] != "compare") {
    std::cerr << "usage: colmap_compare_tool png IN OUT | compare TRUTH.jsonl [--colmap "
                 "IMAGES.txt CAMERAS.txt] [--ours CAMERAS.json] --label NAME\n";
    return 2;
  }
  const Series truth = ReadTruth(args[1]);
  std::string label = "series";
  for (std::size_t k = 2; k < args.size(); ++k) {
    if (args[k] == "--label" && k + 1 < args.size()) label = args[++k];
  }
  for (std::size_t k = 2; k < args.size(); ++k) {
    if (args[k] == "--colmap" && k + 2 < args.size()) {
      PrintRow(label, "COLMAP 3.8", truth, ReadColmap(args[k + 1]), ColmapFocal(args[k + 2]));
      k += 2;
    } else if (args[k] == "--ours" && k + 1 < args.size()) {
      PrintRow(label, "semvis", truth, ReadOurs(args[k + 1]), "parallel projection (affine)");
      ++k;
    } else if (args[k] == "--label") {
      ++k;
    } else {
      std::cerr << "colmap_compare_tool: unknown argument '" << args[k] << "'\n";
      return 2;
    }
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return Main(std::vector<std::string>(argv + 1, argv + argc));
  } catch (const std::exception& e) {
    std::cerr << "colmap_compare_tool: " << e.what() << "\n";
    return 1;
  }
}
