// Projects one model point through a pose and a perspective camera, and round-trips the camera
// through its JSON, with the installed semvis::lie and semvis::camera alone. Prints the pixel.
#include <cmath>
#include <cstdio>

#include "semvis/camera/camera.h"
#include "semvis/camera/camera_io.h"
#include "semvis/lie/se3.h"

int main() {
  semvis::PerspectiveCamera pinhole;
  pinhole.fu = pinhole.fv = 1000;
  pinhole.u0 = 320;
  pinhole.v0 = 240;
  pinhole.width = 640;
  pinhole.height = 480;
  const semvis::Camera camera = semvis::CameraFromJson(semvis::CameraToJson(pinhole), "consumer");
  semvis::SE3::Tangent xi;
  xi << 0.01, -0.02, 0.5, 0, 0, 0.1;  // 0.5 m in front, 0.1 rad about the optical axis
  const Eigen::Vector2d pixel =
      semvis::ProjectModelPoint(camera, semvis::SE3::Exp(xi), Eigen::Vector3d(0.05, 0, 0));
  std::printf("%.6f %.6f\n", pixel.x(), pixel.y());
  return std::isfinite(pixel.x()) && std::isfinite(pixel.y()) ? 0 : 1;
}
