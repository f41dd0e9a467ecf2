// Heap allocations of Tracker::Track in steady state (issue 4, Speed: the per-iteration loop
// allocates nothing; tracker.h promises it).
//
// This binary replaces the global operator new/delete with counting versions, and the
// CMake target links with -Wl,--wrap=malloc,calloc,realloc,free (and the aligned variants),
// so Eigen's dynamic matrices, which call std::malloc directly, are counted too (for code in
// the static semvis libraries and this file; shared libraries call the real malloc).
//
// The documented per-frame budget, all from building the result:
//   1                 TrackResult::bodies
//   2 per body        its covariance (one MatrixXd; the budget keeps a spare)
// None of these depends on the number of iterations: the same budget holds for 1 and for 8
// iterations per image, which is what shows that an iteration allocates nothing. A frame with
// more samples than any before may also grow the tracker's per-sample buffers
// (kScratchGrowth below); most frames do not.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <new>

#include "semvis/track/track_test_util.h"
#include "semvis/track/tracker.h"

namespace {

std::atomic<bool> g_counting{false};
std::atomic<long> g_allocations{0};

void Note() {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
}

}  // namespace

extern "C" {
void* __real_malloc(std::size_t size);
void* __real_calloc(std::size_t n, std::size_t size);
void* __real_realloc(void* p, std::size_t size);
void __real_free(void* p);
int __real_posix_memalign(void** p, std::size_t alignment, std::size_t size);
void* __real_aligned_alloc(std::size_t alignment, std::size_t size);

void* __wrap_malloc(std::size_t size) {
  Note();
  return __real_malloc(size);
}
void* __wrap_calloc(std::size_t n, std::size_t size) {
  Note();
  return __real_calloc(n, size);
}
void* __wrap_realloc(void* p, std::size_t size) {
  Note();
  return __real_realloc(p, size);
}
void __wrap_free(void* p) { __real_free(p); }
int __wrap_posix_memalign(void** p, std::size_t alignment, std::size_t size) {
  Note();
  return __real_posix_memalign(p, alignment, size);
}
void* __wrap_aligned_alloc(std::size_t alignment, std::size_t size) {
  Note();
  return __real_aligned_alloc(alignment, size);
}
}  // extern "C"

namespace {

void* CountedNew(std::size_t size) {
  Note();
  if (void* p = __real_malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}

void* CountedAlignedNew(std::size_t size, std::align_val_t alignment) {
  Note();
  const std::size_t a = std::max(sizeof(void*), static_cast<std::size_t>(alignment));
  void* p = nullptr;
  if (__real_posix_memalign(&p, a, size == 0 ? 1 : size) != 0) throw std::bad_alloc();
  return p;
}

}  // namespace

void* operator new(std::size_t size) { return CountedNew(size); }
void* operator new[](std::size_t size) { return CountedNew(size); }
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  try {
    return CountedNew(size);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  try {
    return CountedNew(size);
  } catch (...) {
    return nullptr;
  }
}
void* operator new(std::size_t size, std::align_val_t a) { return CountedAlignedNew(size, a); }
void* operator new[](std::size_t size, std::align_val_t a) { return CountedAlignedNew(size, a); }
void operator delete(void* p) noexcept { __real_free(p); }
void operator delete[](void* p) noexcept { __real_free(p); }
void operator delete(void* p, std::size_t) noexcept { __real_free(p); }
void operator delete[](void* p, std::size_t) noexcept { __real_free(p); }
void operator delete(void* p, std::align_val_t) noexcept { __real_free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { __real_free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { __real_free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { __real_free(p); }

namespace semvis {
namespace {

using semvis::testing::MakeBox;
using semvis::testing::RenderSupersampled;

constexpr double kUm = 1e-6;

struct Counted {
  TrackResult result;
  long allocations = 0;
};

// The tracker's per-sample buffers (samples, observations, weights, rows, weight scratch,
// leverage, scanned flags; the leverage QR's two) grow, once each, when a frame has more
// samples than any before (the adaptive spacing makes the count wobble by a few): at most this
// many extra allocations on such a frame.
constexpr long kScratchGrowth = 9;
constexpr int kCountedFrames = 5;

Counted CountedTrack(Tracker* tracker, const ImageU16& image) {
  const ImageView<std::uint16_t> view = image.view();
  g_allocations = 0;
  g_counting = true;
  TrackResult r = tracker->Track(view);
  g_counting = false;
  return {std::move(r), g_allocations.load()};
}

long Budget(const TrackResult& r) { return 1 + 2 * static_cast<long>(r.bodies.size()); }

// Three warm-up frames, then five counted ones: each within the budget plus the buffers'
// growth, most of them within the budget itself, for one and for eight iterations per image.
void ExpectSteadyStateBudget(const Camera& camera, const std::vector<TriangleMesh>& meshes,
                             const std::vector<SE3>& truth, const std::vector<SE3>& start,
                             bool se2, const ConstraintSet& constraints = {}) {
  std::vector<RenderBody> bodies;
  for (std::size_t i = 0; i < meshes.size(); ++i) bodies.push_back({&meshes[i], truth[i], static_cast<int>(i)});
  const ImageU16 image = RenderSupersampled(camera, bodies, 4);
  for (int iterations : {1, 8}) {
    TrackerOptions options;
    options.se2 = se2;
    options.max_iterations = options.min_iterations = iterations;
    options.sampling.target_samples_per_body = 250;
    std::vector<EdgeModel> models;
    for (const TriangleMesh& m : meshes) models.push_back(BuildEdgeModel(m));
    Tracker tracker(camera, std::move(models), start, options, constraints);
    for (int frame = 0; frame < 3; ++frame) tracker.Track(image.view());
    int within_budget = 0;
    for (int frame = 0; frame < kCountedFrames; ++frame) {
      const Counted c = CountedTrack(&tracker, image);
      ASSERT_EQ(c.result.bodies.size(), meshes.size());
      int samples = 0;
      for (const BodyTrackResult& b : c.result.bodies) {
        EXPECT_EQ(b.status, TrackStatus::kOk) << b.reason;
        EXPECT_EQ(b.iterations, iterations);
        EXPECT_GT(b.used, 100);
        samples += b.samples;
      }
      const long budget = Budget(c.result);
      // An allocation per iteration would add at least `iterations - 1` on every frame.
      EXPECT_LE(c.allocations, budget + kScratchGrowth)
          << iterations << " iterations, frame " << frame << ", " << samples << " samples";
      if (c.allocations <= budget) ++within_budget;
      std::printf("%d iterations, frame %d: %d samples, %ld allocations (budget %ld)\n",
                  iterations, frame, samples, c.allocations, budget);
    }
    EXPECT_GE(within_budget, kCountedFrames - 2) << iterations << " iterations";
  }
}

// The optimiser may drop an unused allocation; keep each one observable.
void* volatile g_sink = nullptr;

long CountOf(void (*f)()) {
  g_allocations = 0;
  g_counting = true;
  f();
  g_counting = false;
  return g_allocations.load();
}

TEST(TrackerAllocations, CountingHooksSeeNewAndMalloc) {
  EXPECT_EQ(CountOf([] {
              auto* v = new std::vector<double>(100);  // the object and its buffer
              g_sink = v->data();
              delete v;
            }),
            2);
  EXPECT_EQ(CountOf([] {
              void* p = std::malloc(64);
              g_sink = p;
              std::free(p);
            }),
            1);
  EXPECT_EQ(CountOf([] {
              Eigen::MatrixXd m = Eigen::MatrixXd::Zero(7, 7);  // Eigen calls std::malloc
              g_sink = m.data();
            }),
            1);
}

TEST(TrackerAllocations, SE3PerspectiveTwoBodiesSteadyState) {
  PerspectiveCamera camera;
  camera.fu = camera.fv = 0.03 / 0.45e-6;
  camera.u0 = camera.v0 = 255.5;
  camera.width = camera.height = 512;
  const std::vector<TriangleMesh> meshes = {MakeBox(40 * kUm, 40 * kUm, 40 * kUm),
                                            MakeBox(50 * kUm, 30 * kUm, 20 * kUm)};
  const std::vector<SE3> truth = {
      SE3(SO3::Exp(Eigen::Vector3d(0.35, -0.3, 0.2)), Eigen::Vector3d(-70 * kUm, -20 * kUm, 0.03)),
      SE3(SO3::Exp(Eigen::Vector3d(-0.3, 0.25, -0.1)), Eigen::Vector3d(30 * kUm, -10 * kUm, 0.03))};
  SE3::Tangent delta;
  delta << 0.5 * kUm, -0.4 * kUm, 0.0, 0.0, 0.0, 0.01;
  ExpectSteadyStateBudget(camera, meshes, truth, {truth[0] * SE3::Exp(delta), truth[1] * SE3::Exp(-delta)},
                          false);
}

// Two bodies linked except along x of the first, both held on the optical axis, and a bound on
// the first body's rotation about its z axis: the coupled solve with the active-set solver.
TEST(TrackerAllocations, SE3LinkedBodiesWithAnInequalitySteadyState) {
  PerspectiveCamera camera;
  camera.fu = camera.fv = 0.03 / 0.45e-6;
  camera.u0 = camera.v0 = 255.5;
  camera.width = camera.height = 512;
  const std::vector<TriangleMesh> meshes = {MakeBox(40 * kUm, 60 * kUm, 20 * kUm),
                                            MakeBox(40 * kUm, 60 * kUm, 20 * kUm)};
  const SE3 left(SO3::Exp(Eigen::Vector3d(0.2, -0.15, 0.1)), Eigen::Vector3d(-60 * kUm, -30 * kUm, 0.03));
  const SE3 right = left * SE3(SO3(), Eigen::Vector3d(70 * kUm, 0, 0));
  SE3::Tangent delta;
  delta << 0.5 * kUm, -0.4 * kUm, 0.0, 0.0, 0.0, 0.01;
  ConstraintSet constraints;
  TrackConstraint link;
  link.type = ConstraintType::kLinked;
  link.other_body = 1;
  link.free = {Eigen::VectorXd::Unit(6, 0)};
  TrackConstraint axis0, axis1;
  axis1.body = 1;
  TrackConstraint bound;
  bound.type = ConstraintType::kInequality;
  bound.twist = Eigen::VectorXd::Unit(6, 5);
  bound.max = 0.05;
  constraints.constraints = {link, axis0, axis1, bound};
  ExpectSteadyStateBudget(camera, meshes, {left, right}, {left * SE3::Exp(delta), right * SE3::Exp(delta)},
                          false, constraints);
}

TEST(TrackerAllocations, SE2ParallelSteadyState) {
  ParallelCamera camera;
  camera.k = 1.0 / 0.2e-6;
  camera.u0 = camera.v0 = 255.5;
  camera.width = camera.height = 512;
  const std::vector<TriangleMesh> meshes = {MakeBox(40 * kUm, 25 * kUm, 3 * kUm)};
  const std::vector<SE3> truth = {
      SE3(SO3::Exp(Eigen::Vector3d(0, 0, 0.3)), Eigen::Vector3d(-15 * kUm, -14 * kUm, 0.01))};
  SE3::Tangent delta;
  delta << 0.3 * kUm, 0.25 * kUm, 0.0, 0.0, 0.0, 0.02;
  ExpectSteadyStateBudget(camera, meshes, truth, {truth[0] * SE3::Exp(delta)}, true);
}

}  // namespace
}  // namespace semvis
