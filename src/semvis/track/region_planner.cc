#include "semvis/track/region_planner.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <sstream>
#include <utility>

#include "semvis/core/check.h"

namespace semvis {
namespace {

using Vector6 = Eigen::Matrix<double, 6, 1>;
using Matrix6 = Eigen::Matrix<double, 6, 6>;
using SmallMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 6, 6>;
using SmallSolver = Eigen::SelfAdjointEigenSolver<SmallMatrix>;

constexpr double kInf = std::numeric_limits<double>::infinity();
// Rounds of the guard per body: each adds the samples it estimates the weakest direction needs
// (with some overshoot), so a handful suffice; the cap only bounds a pathological spectrum.
constexpr int kMaxGuardRounds = 32;
constexpr double kGuardOvershoot = 1.25;
constexpr std::size_t kBisectionSlack = 8;

// Inclusive pixel rectangle.
struct Rect {
  int u0 = 0, v0 = 0, u1 = -1, v1 = -1;
  int Width() const { return u1 - u0 + 1; }
  int Height() const { return v1 - v0 + 1; }
  bool Empty() const { return u1 < u0 || v1 < v0; }
};

bool Overlap(const Rect& a, const Rect& b) {
  return a.u0 <= b.u1 && b.u0 <= a.u1 && a.v0 <= b.v1 && b.v0 <= a.v1;
}
bool Contains(const Rect& outer, const Rect& inner) {
  return outer.u0 <= inner.u0 && inner.u1 <= outer.u1 && outer.v0 <= inner.v0 && inner.v1 <= outer.v1;
}
Rect Union(const Rect& a, const Rect& b) {
  return {std::min(a.u0, b.u0), std::min(a.v0, b.v0), std::max(a.u1, b.u1), std::max(a.v1, b.v1)};
}

// One region's share of timing.h's model: settle, then its lines with their flyback.
struct RegionCost {
  double dwell_s = 0, settle_s = 0, flyback_s = 0;
  double operator()(const Rect& r) const {
    return settle_s + r.Height() * (r.Width() * dwell_s + flyback_s);
  }
};

// Grows [lo, hi] to at least `size` pixels about its centre, inside [0, limit).
void GrowAxis(int size, int limit, int* lo, int* hi) {
  size = std::min(size, limit);
  const int missing = size - (*hi - *lo + 1);
  if (missing <= 0) return;
  *lo -= missing / 2;
  *hi += missing - missing / 2;
  if (*lo < 0) {
    *hi -= *lo;
    *lo = 0;
  }
  if (*hi > limit - 1) {
    *lo -= *hi - (limit - 1);
    *hi = limit - 1;
  }
}

struct BodyData {
  std::vector<int> order;  // used samples, by decreasing score
  int rank = 0;
  int q = 0;               // determined directions
  double full_condition = kInf;
};

struct Build {
  std::vector<Rect> rects;
  std::vector<char> selected;    // per sample
  std::vector<int> selected_by_leverage, guard_added, filled;  // per body
  std::vector<double> condition;                       // per body
  ScanRequest request;
  double duration_s = kInf;
};

struct GuardGain {
  double per_second = 0;  // information along the weakest direction per second of scan time
  double info = 0;        // (row . v)^2
  int index = 0;          // sample
};

class Planner {
 public:
  Planner(std::span<const PlannerSample> samples, std::span<const PlannerBody> bodies,
          const ScanController& controller, const ScanRequest& full_frame,
          const RegionPlannerOptions& options)
      : samples_(samples), bodies_(bodies), controller_(controller), full_frame_(full_frame),
        options_(options) {}

  RegionPlan Run();

 private:
  void Prepare();
  Build Make(std::size_t k) const;
  void Guard(int body, Build* build) const;
  double MarginalCost(int i, std::span<const int> selected) const;
  double Condition(int body, const std::vector<char>& selected) const;
  void Fill(double budget_s, Build* build) const;
  std::vector<Rect> Cluster(const std::vector<char>& selected) const;
  void Insert(const Rect& box, std::vector<Rect>* clusters) const;
  void Settle(std::size_t i, std::vector<Rect>* clusters) const;
  double Duration(const std::vector<Rect>& rects) const;  // timing.h's model, locally
  void SetRequest(Build* build) const;
  RegionPlan Finish(Build build, double lambda) const;

  std::span<const PlannerSample> samples_;
  std::span<const PlannerBody> bodies_;
  const ScanController& controller_;
  const ScanRequest& full_frame_;
  const RegionPlannerOptions& options_;

  int dof_ = 6;
  RegionCost cost_;
  int max_regions_ = 0;
  std::vector<double> score_;       // per sample; 0 when unused
  std::vector<Vector6> info_row_;   // per sample: sqrt(w) P^T S row, q entries (body metric)
  std::vector<Rect> box_;           // per sample, empty when it cannot be scanned
  std::vector<int> order_;          // used, scannable samples by decreasing score
  std::vector<BodyData> body_data_;
};

void Planner::Prepare() {
  dof_ = options_.se2 ? 3 : 6;
  const ScanCapabilities& caps = controller_.capabilities();
  cost_.dwell_s = controller_.QuantizeDwell(full_frame_.regions.front().dwell_s);
  cost_.settle_s = caps.region_settle_s;
  cost_.flyback_s = caps.line_flyback_s;
  max_regions_ = caps.max_regions;
  if (options_.max_regions > 0) max_regions_ = std::min(max_regions_, options_.max_regions);

  const std::size_t n = samples_.size();
  const int width = full_frame_.image_width, height = full_frame_.image_height;
  const double reach = options_.search_half_length_px + options_.margin_px;
  score_.assign(n, 0.0);
  info_row_.assign(n, Vector6::Zero());
  box_.assign(n, Rect{});
  for (std::size_t i = 0; i < n; ++i) {
    const PlannerSample& s = samples_[i];
    const Eigen::Vector2d end = s.pixel + bodies_[s.body].predicted_motion_px;
    Rect r{static_cast<int>(std::floor(std::min(s.pixel.x(), end.x()) - reach)),
           static_cast<int>(std::floor(std::min(s.pixel.y(), end.y()) - reach)),
           static_cast<int>(std::ceil(std::max(s.pixel.x(), end.x()) + reach)),
           static_cast<int>(std::ceil(std::max(s.pixel.y(), end.y()) + reach))};
    r.u0 = std::max(r.u0, 0);
    r.v0 = std::max(r.v0, 0);
    r.u1 = std::min(r.u1, width - 1);
    r.v1 = std::min(r.v1, height - 1);
    if (!r.Empty()) {
      GrowAxis(options_.min_region_px, width, &r.u0, &r.u1);
      GrowAxis(options_.min_region_px, height, &r.v0, &r.v1);
    }
    box_[i] = r;
  }

  // Decreasing score; ties by index, so that plans are reproducible.
  const auto by_score = [&](int a, int c) { return score_[a] != score_[c] ? score_[a] > score_[c] : a < c; };
  // Per body: leverage over the used rows (sec. 4.6), and the determined directions of the
  // full information in the body metric.
  const int nb = static_cast<int>(bodies_.size());
  body_data_.assign(nb, BodyData{});
  std::vector<int> used;
  std::vector<JacobianRow> rows;
  std::vector<double> weights, leverage;
  LeverageQr qr;
  Eigen::MatrixXd basis = Eigen::MatrixXd::Identity(6, dof_);
  std::vector<std::vector<int>> used_by_body(nb);
  for (std::size_t i = 0; i < n; ++i) {
    if (samples_[i].weight > 0.0) used_by_body[samples_[i].body].push_back(static_cast<int>(i));
  }
  for (int b = 0; b < nb; ++b) {
    used.swap(used_by_body[b]);
    rows.clear();
    weights.clear();
    for (int i : used) {
      rows.push_back(samples_[i].row);
      weights.push_back(samples_[i].weight);
    }
    BodyData& data = body_data_[b];
    if (used.empty()) continue;
    leverage.assign(used.size(), 0.0);
    data.rank = qr.Compute(rows, weights, basis, leverage);
    const int m = static_cast<int>(used.size());

    // x = S u: a unit of u moves the body by one pixel (tracker.cc, SolveGroup).
    const PlannerBody& body = bodies_[b];
    Vector6 scale = Vector6::Zero();
    for (int c = 0; c < dof_; ++c) {
      const bool rotation = options_.se2 ? c == 2 : c >= 3;
      scale(c) = rotation ? 1.0 / body.radius_px : body.pixel_size_m;
    }
    Matrix6 full = Matrix6::Zero();
    for (int k = 0; k < m; ++k) {
      const Vector6 r = rows[k].transpose().cwiseProduct(scale);
      full.noalias() += weights[k] * r * r.transpose();
    }
    SmallSolver solver(SmallMatrix(full.topLeftCorner(dof_, dof_)));
    const Eigen::VectorXd e = solver.eigenvalues();  // ascending
    const double e_max = e(dof_ - 1);
    int first = dof_;
    if (e_max > 0.0) {
      while (first > 0 && e(first - 1) >= e_max / options_.max_condition) --first;
    }
    data.q = dof_ - first;
    data.full_condition = data.q > 0 ? e_max / e(first) : kInf;
    // The determined directions as the first q columns, zero-padded to 6 x 6 (fixed sizes in
    // the loops below).
    Matrix6 p = Matrix6::Zero();
    p.topLeftCorner(dof_, data.q) = solver.eigenvectors().rightCols(data.q);
    for (int k = 0; k < m; ++k) {
      const int i = used[k];
      if (data.rank > 0) score_[i] = leverage[k] * m / data.rank;
      const Vector6 r = rows[k].transpose().cwiseProduct(scale);
      info_row_[i].noalias() = std::sqrt(weights[k]) * (p.transpose() * r);
      if (!box_[i].Empty()) data.order.push_back(i);
    }
    std::sort(data.order.begin(), data.order.end(), by_score);
    order_.insert(order_.end(), data.order.begin(), data.order.end());
  }
  std::sort(order_.begin(), order_.end(), by_score);
}

// Scan time that sample i's box adds to a selection: the growth of the cheapest selected
// sample's box it overlaps, else a region of its own. A first-order estimate for ordering the
// guard's candidates; the clustering decides the real regions.
double Planner::MarginalCost(int i, std::span<const int> selected) const {
  double best = cost_(box_[i]);
  for (int j : selected) {
    if (!Overlap(box_[i], box_[j])) continue;
    best = std::min(best, cost_(Union(box_[i], box_[j])) - cost_(box_[j]));
  }
  return std::max(best, cost_.dwell_s);  // a sample already covered still costs its search
}

// Adds to body `body`'s selection the samples its weakest determined direction needs.
void Planner::Guard(int body, Build* build) const {
  const BodyData& data = body_data_[body];
  const int q = data.q;
  std::vector<char>& selected = build->selected;
  if (q == 0) {
    build->condition[body] = kInf;
    return;
  }
  // Entries beyond q are zero (Prepare), so the 6 x 6 sums hold the q x q information.
  Matrix6 info = Matrix6::Zero();
  for (int i : data.order) {
    if (selected[i]) info.noalias() += info_row_[i] * info_row_[i].transpose();
  }
  std::vector<GuardGain> gain;
  std::vector<int> chosen;  // the selected samples (all bodies), for MarginalCost
  SmallSolver solver;
  double condition = kInf;
  for (int round = 0; round <= kMaxGuardRounds; ++round) {
    // Most selections pass: test on the eigenvalues alone, which cost a fraction of the vectors.
    solver.compute(SmallMatrix(info.topLeftCorner(q, q)), Eigen::EigenvaluesOnly);
    double e_min = solver.eigenvalues()(0), e_max = solver.eigenvalues()(q - 1);
    condition = e_min > 0.0 ? e_max / e_min : kInf;
    if (condition <= options_.max_condition || round == kMaxGuardRounds) break;
    solver.compute(SmallMatrix(info.topLeftCorner(q, q)));
    e_min = solver.eigenvalues()(0);
    e_max = solver.eigenvalues()(q - 1);
    // Raise the weakest direction v to e_max / max_condition: to first order each added sample
    // adds (r . v)^2 along it.
    Vector6 v = Vector6::Zero();
    for (int c = 0; c < q; ++c) v(c) = solver.eigenvectors()(c, 0);
    const double need = kGuardOvershoot * std::max(0.0, e_max / options_.max_condition - e_min);
    // Best information per unit of scan time first: a sample inside or beside a region
    // already planned costs only the region's growth, a lone one a region of its own (settle
    // and flyback). By information alone the smallest observable plan of a static gripper
    // took an extra far region and missed a 5x target by 2% (32.4 against 33.1 Hz).
    gain.clear();
    chosen.clear();
    for (std::size_t j = 0; j < selected.size(); ++j) {
      if (selected[j]) chosen.push_back(static_cast<int>(j));
    }
    for (int i : data.order) {
      if (selected[i]) continue;
      const double g = info_row_[i].dot(v);
      if (g * g > 0.0) gain.push_back({g * g / MarginalCost(i, chosen), g * g, i});
    }
    if (gain.empty()) break;
    std::sort(gain.begin(), gain.end(), [](const GuardGain& a, const GuardGain& c) {
      return a.per_second != c.per_second ? a.per_second > c.per_second : a.index < c.index;
    });
    double added = 0.0;
    for (const GuardGain& candidate : gain) {
      const int i = candidate.index;
      selected[i] = 1;
      ++build->guard_added[body];
      info.noalias() += info_row_[i] * info_row_[i].transpose();
      added += candidate.info;
      if (added >= need) break;
    }
  }
  build->condition[body] = condition;
}

// Merges cluster i with every cluster it overlaps or scans faster with, until none is left.
void Planner::Settle(std::size_t i, std::vector<Rect>* clusters) const {
  std::vector<Rect>& c = *clusters;
  for (bool merged = true; merged;) {
    merged = false;
    for (std::size_t j = 0; j < c.size(); ++j) {
      if (j == i) continue;
      const Rect u = Union(c[i], c[j]);
      if (Overlap(c[i], c[j]) || cost_(u) <= cost_(c[i]) + cost_(c[j])) {
        c[i] = u;
        c[j] = c.back();
        c.pop_back();
        if (i == c.size()) i = j;  // cluster i was the last one and moved into j
        merged = true;
        break;
      }
    }
  }
}

// Greedy step: the box joins the cluster it overlaps or scans faster with (the cheapest such),
// and that cluster then absorbs whatever it has come to overlap.
void Planner::Insert(const Rect& box, std::vector<Rect>* clusters) const {
  std::vector<Rect>& c = *clusters;
  std::size_t best = c.size();
  double best_delta = kInf;
  for (std::size_t i = 0; i < c.size(); ++i) {
    if (Contains(c[i], box)) return;
    const double delta = cost_(Union(c[i], box)) - cost_(c[i]) - cost_(box);
    if ((delta <= 0.0 || Overlap(c[i], box)) && delta < best_delta) {
      best = i;
      best_delta = delta;
    }
  }
  if (best == c.size()) {
    c.push_back(box);
  } else {
    c[best] = Union(c[best], box);
    Settle(best, clusters);
  }
}

double Planner::Duration(const std::vector<Rect>& rects) const {
  double d = controller_.capabilities().request_overhead_s;
  for (const Rect& r : rects) d += cost_(r);
  return d;
}

std::vector<Rect> Planner::Cluster(const std::vector<char>& selected) const {
  std::vector<Rect> clusters;
  for (int i : order_) {
    if (selected[i]) Insert(box_[i], &clusters);
  }
  // The controller's region limit: merge the cheapest pair, then whatever that one overlaps.
  while (static_cast<int>(clusters.size()) > max_regions_) {
    std::size_t a = 0, b = 1;
    double best = kInf;
    for (std::size_t i = 0; i < clusters.size(); ++i) {
      for (std::size_t j = i + 1; j < clusters.size(); ++j) {
        const double delta = cost_(Union(clusters[i], clusters[j])) - cost_(clusters[i]) - cost_(clusters[j]);
        if (delta < best) {
          best = delta;
          a = i;
          b = j;
        }
      }
    }
    clusters[a] = Union(clusters[a], clusters[b]);
    clusters[b] = clusters.back();
    clusters.pop_back();
    Settle(a == clusters.size() ? b : a, &clusters);
  }
  return clusters;
}

// The plan of the top k samples by score (plus each body's minimum and the guard's additions).
Build Planner::Make(std::size_t k) const {
  const int nb = static_cast<int>(bodies_.size());
  Build build;
  build.selected.assign(samples_.size(), 0);
  build.selected_by_leverage.assign(nb, 0);
  build.guard_added.assign(nb, 0);
  build.filled.assign(nb, 0);
  build.condition.assign(nb, kInf);
  for (std::size_t j = 0; j < k && j < order_.size(); ++j) build.selected[order_[j]] = 1;
  for (int b = 0; b < nb; ++b) {
    const std::vector<int>& order = body_data_[b].order;
    const std::size_t top = std::min<std::size_t>(order.size(), options_.min_samples_per_body);
    for (std::size_t j = 0; j < top; ++j) build.selected[order[j]] = 1;
    for (int i : order) build.selected_by_leverage[b] += build.selected[i];
    Guard(b, &build);
  }
  build.rects = Cluster(build.selected);
  SetRequest(&build);
  return build;
}

void Planner::SetRequest(Build* build) const {
  // Top to bottom, so that the beam sweeps the field once.
  std::sort(build->rects.begin(), build->rects.end(),
            [](const Rect& x, const Rect& y) { return x.v0 != y.v0 ? x.v0 < y.v0 : x.u0 < y.u0; });
  build->request = full_frame_;
  build->request.regions.clear();
  const double dwell_s = full_frame_.regions.front().dwell_s;
  for (const Rect& r : build->rects) build->request.regions.push_back({r.u0, r.v0, r.Width(), r.Height(), dwell_s});
  build->duration_s = build->request.regions.empty() ? kInf : controller_.EstimateDuration(build->request);
}

double Planner::Condition(int body, const std::vector<char>& selected) const {
  const BodyData& data = body_data_[body];
  if (data.q == 0) return kInf;
  Matrix6 info = Matrix6::Zero();
  for (int i : data.order) {
    if (selected[i]) info.noalias() += info_row_[i] * info_row_[i].transpose();
  }
  SmallSolver solver(SmallMatrix(info.topLeftCorner(data.q, data.q)), Eigen::EigenvaluesOnly);
  const double e_min = solver.eigenvalues()(0), e_max = solver.eigenvalues()(data.q - 1);
  return e_min > 0.0 ? e_max / e_min : kInf;
}

// The bisection stops where one more sample by score overruns the budget, which may leave much
// of it unused when that sample would open a new region. Spend the rest on the next samples by
// score that fit (most grow a region by a few lines), judged by the local timing model plus the
// controller's own difference from it; kept only if the controller confirms the budget and the
// guard still holds.
void Planner::Fill(double budget_s, Build* build) const {
  Build filled = *build;
  const double extra_s = build->duration_s - Duration(build->rects);
  std::vector<Rect> trial;
  for (int i : order_) {
    if (filled.selected[i]) continue;
    trial = filled.rects;
    Insert(box_[i], &trial);
    if (static_cast<int>(trial.size()) > max_regions_ || Duration(trial) + extra_s > budget_s) continue;
    filled.rects.swap(trial);
    filled.selected[i] = 1;
    ++filled.filled[samples_[i].body];
  }
  SetRequest(&filled);
  if (!(filled.duration_s <= budget_s)) return;
  for (std::size_t b = 0; b < bodies_.size(); ++b) {
    if (filled.filled[b] == 0) continue;
    filled.condition[b] = Condition(static_cast<int>(b), filled.selected);
    if (filled.condition[b] > std::max(options_.max_condition, build->condition[b])) return;
  }
  *build = std::move(filled);
}

RegionPlan Planner::Finish(Build build, double lambda) const {
  RegionPlan plan;
  plan.request = std::move(build.request);
  plan.lambda = lambda;
  plan.duration_s = build.duration_s;
  plan.rate_hz = 1.0 / build.duration_s;
  plan.bodies.resize(bodies_.size());
  for (std::size_t b = 0; b < bodies_.size(); ++b) {
    BodyRegionPlan& body = plan.bodies[b];
    const BodyData& data = body_data_[b];
    for (const PlannerSample& s : samples_) body.used += s.body == static_cast<int>(b) && s.weight > 0.0;
    body.rank = data.rank;
    body.determined = data.q;
    body.selected = build.selected_by_leverage[b];
    body.guard_added = build.guard_added[b];
    body.filled = build.filled[b];
    body.condition = build.condition[b];
    body.full_condition = data.full_condition;
    if (!data.order.empty()) plan.condition = std::max(plan.condition, body.condition);
  }
  for (std::size_t i = 0; i < samples_.size(); ++i) {
    if (build.selected[i]) plan.selected.push_back(static_cast<int>(i));
  }
  return plan;
}

RegionPlan Planner::Run() {
  Prepare();
  if (order_.empty()) {
    RegionPlan plan;
    plan.status = RegionPlanStatus::kNoSamples;
    plan.reason = "no body has a sample the tracker used: planning the full frame";
    plan.request = full_frame_;
    plan.duration_s = controller_.EstimateDuration(full_frame_);
    plan.rate_hz = 1.0 / plan.duration_s;
    plan.target_reachable = options_.target_hz <= 0.0 || plan.rate_hz >= options_.target_hz;
    plan.bodies.resize(bodies_.size());
    return plan;
  }
  const std::size_t m = order_.size();
  // Strictly above lambda: the threshold that selects exactly the top k is the (k+1)-th score.
  const auto threshold = [&](std::size_t k) { return k < m ? score_[order_[k]] : 0.0; };
  if (options_.target_hz <= 0.0) {
    std::size_t k = 0;
    while (k < m && score_[order_[k]] > options_.lambda) ++k;
    return Finish(Make(k), options_.lambda);
  }

  const double budget_s = 1.0 / options_.target_hz;
  Build low = Make(0);
  if (!(low.duration_s <= budget_s)) {
    const std::size_t regions = low.rects.size();
    const double duration_s = low.duration_s;
    RegionPlan plan = Finish(std::move(low), threshold(0));
    plan.status = RegionPlanStatus::kTargetUnreachable;
    plan.target_reachable = false;
    std::ostringstream reason;
    reason.precision(4);
    reason << "target " << options_.target_hz << " Hz (" << 1e3 * budget_s
           << " ms per scan) is out of reach: the smallest observable plan, " << regions
           << " regions around " << plan.selected.size() << " samples, scans in " << 1e3 * duration_s
           << " ms (" << plan.rate_hz << " Hz)";
    plan.reason = reason.str();
    return plan;
  }
  Build high = Make(m);
  if (high.duration_s <= budget_s) return Finish(std::move(high), threshold(m));
  // Invariant: top `lo` fits the budget, top `hi` does not. The fill below spends what the
  // last kBisectionSlack samples would, so the bisection stops that short of exact.
  std::size_t lo = 0, hi = m;
  while (hi - lo > kBisectionSlack) {
    const std::size_t mid = lo + (hi - lo) / 2;
    Build b = Make(mid);
    if (b.duration_s <= budget_s) {
      lo = mid;
      low = std::move(b);
    } else {
      hi = mid;
    }
  }
  Fill(budget_s, &low);
  return Finish(std::move(low), threshold(lo));
}

bool Finite(const Eigen::Vector2d& v) { return std::isfinite(v.x()) && std::isfinite(v.y()); }

}  // namespace

const char* RegionPlanStatusName(RegionPlanStatus status) {
  switch (status) {
    case RegionPlanStatus::kOk: return "ok";
    case RegionPlanStatus::kTargetUnreachable: return "target_unreachable";
    case RegionPlanStatus::kNoSamples: return "no_samples";
  }
  return "unknown";
}

RegionPlannerOptions RegionPlannerOptions::FromTracker(const TrackerOptions& tracker) {
  RegionPlannerOptions options;
  options.search_half_length_px = tracker.search.half_length_px;
  const double m = std::ceil(3.0 * tracker.smoothing_sigma_px) + 2.0;  // tracker.cc, LineScanned
  const double l = tracker.search.half_length_px;
  options.margin_px = std::ceil(std::hypot(l + 1.0 + m, m) - l) + 1.0;
  options.se2 = tracker.se2;
  options.min_samples_per_body = tracker.loss.min_samples;
  return options;
}

std::string RegionPlannerOptions::Problem() const {
  std::ostringstream p;
  if (!(std::isfinite(lambda) && lambda >= 0)) p << "lambda must be >= 0 and finite, got " << lambda;
  else if (!(std::isfinite(target_hz) && target_hz >= 0)) p << "target_hz must be >= 0 and finite, got " << target_hz;
  else if (search_half_length_px < 0) p << "search_half_length_px must be >= 0, got " << search_half_length_px;
  else if (!(std::isfinite(margin_px) && margin_px >= 0)) p << "margin_px must be >= 0 and finite, got " << margin_px;
  else if (min_region_px < 1) p << "min_region_px must be >= 1, got " << min_region_px;
  else if (max_regions < 0) p << "max_regions must be >= 0 (0: the controller's), got " << max_regions;
  else if (min_samples_per_body < 0) p << "min_samples_per_body must be >= 0, got " << min_samples_per_body;
  else if (!(std::isfinite(max_condition) && max_condition >= 1)) p << "max_condition must be >= 1 and finite, got " << max_condition;
  return p.str();
}

RegionPlan PlanRegions(std::span<const PlannerSample> samples, std::span<const PlannerBody> bodies,
                       const ScanController& controller, const ScanRequest& full_frame,
                       const RegionPlannerOptions& options) {
  const std::string problem = options.Problem();
  SEMVIS_CHECK(problem.empty(), "region planner options: " << problem);
  SEMVIS_CHECK(full_frame.image_width > 0 && full_frame.image_height > 0 && !full_frame.regions.empty(),
               "the full-frame request needs a grid and a region, got " << full_frame.image_width << " x "
                                                                        << full_frame.image_height << " with "
                                                                        << full_frame.regions.size() << " regions");
  SEMVIS_CHECK(std::isfinite(full_frame.regions.front().dwell_s) && full_frame.regions.front().dwell_s > 0,
               "the full-frame dwell must be positive, got " << full_frame.regions.front().dwell_s << " s");
  for (std::size_t b = 0; b < bodies.size(); ++b) {
    const PlannerBody& body = bodies[b];
    SEMVIS_CHECK(std::isfinite(body.pixel_size_m) && body.pixel_size_m > 0,
                 "body " << b << ": pixel size must be positive, got " << body.pixel_size_m << " m");
    SEMVIS_CHECK(std::isfinite(body.radius_px) && body.radius_px > 0,
                 "body " << b << ": radius must be positive, got " << body.radius_px << " px");
    SEMVIS_CHECK(Finite(body.predicted_motion_px), "body " << b << ": predicted motion is not finite");
  }
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const PlannerSample& s = samples[i];
    SEMVIS_CHECK(s.body >= 0 && s.body < static_cast<int>(bodies.size()),
                 "sample " << i << ": body " << s.body << " of " << bodies.size());
    SEMVIS_CHECK(Finite(s.pixel) && s.row.allFinite() && std::isfinite(s.weight) && s.weight >= 0,
                 "sample " << i << ": pixel, row and weight must be finite (weight >= 0)");
  }
  return Planner(samples, bodies, controller, full_frame, options).Run();
}

namespace {

// Per body: the median weight of its used samples (0 when none).
std::vector<double> NominalWeights(const std::vector<EdgeSample>& samples, const std::vector<double>& weights,
                                   const std::vector<std::uint8_t>& scanned, std::size_t bodies) {
  std::vector<std::vector<double>> used(bodies);
  for (std::size_t i = 0; i < samples.size() && i < weights.size(); ++i) {
    if (weights[i] > 0 && (i >= scanned.size() || scanned[i])) used[samples[i].body].push_back(weights[i]);
  }
  std::vector<double> nominal(bodies, 0.0);
  for (std::size_t b = 0; b < bodies; ++b) {
    if (used[b].empty()) continue;
    auto mid = used[b].begin() + used[b].size() / 2;
    std::nth_element(used[b].begin(), mid, used[b].end());
    nominal[b] = *mid;
  }
  return nominal;
}

}  // namespace

RegionPlan PlanRegions(const Tracker& tracker, const std::vector<Eigen::Vector2d>& predicted_motion_px,
                       const ScanController& controller, const ScanRequest& full_frame,
                       const RegionPlannerOptions& options) {
  const Camera& camera = tracker.camera();
  const std::vector<EdgeModel>& models = tracker.models();
  const std::vector<SE3>& poses = tracker.poses();
  SEMVIS_CHECK(predicted_motion_px.size() == models.size(),
               "predicted motion: " << predicted_motion_px.size() << " entries for " << models.size() << " bodies");
  SEMVIS_CHECK(full_frame.image_width == Width(camera) && full_frame.image_height == Height(camera),
               "the full frame is " << full_frame.image_width << " x " << full_frame.image_height
                                    << " px, the tracker's camera " << Width(camera) << " x " << Height(camera));
  std::vector<PlannerBody> bodies(models.size());
  for (std::size_t b = 0; b < models.size(); ++b) {
    const double pixel_m = PixelSizeAt(camera, poses[b] * models[b].centre_in_model);
    bodies[b].pixel_size_m = std::max(pixel_m, 1e-15);
    bodies[b].radius_px = std::max(models[b].radius_m, 1e-12) / bodies[b].pixel_size_m;
    bodies[b].predicted_motion_px = predicted_motion_px[b];
  }
  const std::vector<EdgeSample>& edge_samples = tracker.last_samples();
  const std::vector<double>& weights = tracker.last_weights();
  const std::vector<JacobianRow>& rows = tracker.last_rows();
  SEMVIS_CHECK(weights.size() == edge_samples.size() && rows.size() >= edge_samples.size(),
               "the tracker's last samples, weights and rows differ in size");
  const std::vector<std::uint8_t>& scanned = tracker.last_scanned();
  const std::vector<double> nominal = NominalWeights(edge_samples, weights, scanned, models.size());
  std::vector<PlannerSample> samples(edge_samples.size());
  for (std::size_t i = 0; i < edge_samples.size(); ++i) {
    const EdgeSample& e = edge_samples[i];
    samples[i].body = e.body;
    // At the final pose, which the last iteration's rows preceded by one small update.
    samples[i].pixel = Project(camera, poses[e.body] * e.p_in_model);
    samples[i].row = rows[i];
    // A sample the last (partial) scan left out has no weight of its own; it gets its body's
    // median, so that the plan can return to edges a region left out when they carry the
    // information (otherwise a plan could only ever shrink to what it scanned before).
    samples[i].weight = i < scanned.size() && !scanned[i] ? nominal[e.body] : weights[i];
    if (!Finite(samples[i].pixel)) samples[i].weight = 0.0;  // behind a perspective camera
    if (!Finite(samples[i].pixel)) samples[i].pixel = e.pixel;
  }
  return PlanRegions(samples, bodies, controller, full_frame, options);
}

}  // namespace semvis
