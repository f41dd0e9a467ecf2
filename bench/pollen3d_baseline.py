#!/usr/bin/python3
"""pollen3d's dense method as a baseline for semvis's dense stage (issue 17, side by side).

The method as pollen3d's public source describes it (src/lib/p3d/stereo/: rectification by an
in-plane rotation of each image that makes the affine epipolar lines horizontal, plus an integer
vertical shift from the matched points; cv::StereoSGBM with P1 = 8 bs^2 and P2 = 32 bs^2; a
speckle filter and a bilateral filter on the disparity), written anew here with OpenCV's Python
bindings (Debian python3-opencv) and numpy:

  per pair (i, i + gap): SIFT + ratio test -> the affine fundamental matrix by RANSAC (seeded) ->
  rotation angles of both images from its epipolar line directions -> integer vertical shift ->
  SGBM over the matches' disparity range -> speckle + bilateral filter -> every valid pixel
  triangulated with the TRUE affine cameras of the simulator (pollen3d would use its own
  autocalibrated ones: this favours the baseline) -> a point in the model frame.

Measured against the analytic relief (the generator's ReliefHeight, written again below; kinds
steps, sphere, groove) on all pairs' points pooled, with the definitions of semvis_dense_eval:
pad step heights (ISO 5436-1 style: common slope, two offsets; pad interior 2 um clear of the
walls against a 6 um substrate ring around it), sphere radius (points within 85% of the cap's
base radius), groove wall angles, and the mean distance to the true surface (|z - h| cos(slope),
the first-order normal distance) over the object size (bounding-box diagonal of the points).

Usage (from the repository root):
  build/src/semvis/apps/semvis simulate scenarios/relief_steps_1024.json -o /tmp/steps
  /usr/bin/python3 bench/pollen3d_baseline.py /tmp/steps --kind steps [--gap 1] [--block 5]
Prints one markdown table; --json PATH also writes the numbers.
"""
import argparse
import json
import math
import os
import sys

import numpy as np

try:
    import cv2
except ImportError:
    sys.exit("pollen3d_baseline.py: needs OpenCV's Python bindings (Debian: python3-opencv)")

# The scenarios' relief (scenarios/relief_*_1024.json; mesh/generators.h ReliefOptions).
SIZE = 140e-6
SPACING = 0.5e-6
STEP = 0.5e-6
SPHERE_R, SPHERE_CZ = 20e-6, -10e-6
GROOVE_W, GROOVE_DEG = 20e-6, 54.7356


def pads():
    return [((k - 1) * 0.3 * SIZE - 0.1 * SIZE, (k - 1) * 0.3 * SIZE + 0.1 * SIZE,
             -0.25 * SIZE, 0.25 * SIZE, (k + 1) * STEP) for k in range(3)]


def relief_height(kind, x, y):
    """ReliefHeight of mesh/generators.cc, vectorised."""
    if kind == "steps":
        z = np.zeros_like(x)
        ramp = lambda d: np.clip(1 - d / SPACING, 0, 1)
        for x0, x1, y0, y1, h in pads():
            dx = np.maximum(np.maximum(x0 - x, x - x1), 0)
            dy = np.maximum(np.maximum(y0 - y, y - y1), 0)
            z = np.maximum(z, h * ramp(dx) * ramp(dy))
        return z
    if kind == "sphere":
        r2 = x * x + y * y
        cap = SPHERE_CZ + np.sqrt(np.maximum(SPHERE_R ** 2 - r2, 0))
        return np.where(r2 < SPHERE_R ** 2, np.maximum(cap, 0), 0.0)
    if kind == "groove":
        return -np.maximum(0, (GROOVE_W / 2 - np.abs(x)) * math.tan(math.radians(GROOVE_DEG)))
    raise ValueError(kind)


def load_series(folder):
    cam = json.load(open(os.path.join(folder, "camera.json")))
    if cam.get("model") != "parallel":
        sys.exit(f"{folder}/camera.json: need a parallel camera, got {cam.get('model')}")
    frames = [json.loads(l) for l in open(os.path.join(folder, "ground_truth.jsonl")) if l.strip()]
    images, cameras = [], []
    for f in frames:
        raw = cv2.imread(os.path.join(folder, f["file"]), cv2.IMREAD_UNCHANGED)
        if raw is None:
            sys.exit(f"{folder}/{f['file']}: cannot read")
        lo, hi = np.percentile(raw, [0.5, 99.5])
        images.append(np.clip((raw.astype(np.float64) - lo) * 255.0 / max(hi - lo, 1), 0, 255).astype(np.uint8))
        r = np.array(f["pose"]["rotation"], float)
        t = np.array(f["pose"]["translation"], float)
        # pixel = k (R X + t)_xy + (u0, v0): a 2x3 matrix and an offset.
        cameras.append((cam["k"] * r[:2], cam["k"] * t[:2] + np.array([cam["u0"], cam["v0"]])))
    return images, cameras, 1.0 / cam["k"]


def affine_fundamental(pl, pr, rng, iterations=2000, threshold_px=1.0):
    """a u' + b v' + c u + d v + e = 0 by RANSAC on 4-point samples, refit on the inliers."""
    data = np.hstack([pr, pl])  # u', v', u, v

    def fit(rows):
        mean = rows.mean(axis=0)
        _, _, vt = np.linalg.svd(rows - mean)
        n = vt[-1]
        return n, -n @ mean

    def distance(n, e):
        # Distance of the 4D point to the hyperplane: the symmetric epipolar distance scale.
        return np.abs(data @ n + e) / np.linalg.norm(n)

    best, best_count = None, -1
    for _ in range(iterations):
        idx = rng.choice(len(data), 4, replace=False)
        n, e = fit(data[idx])
        count = int((distance(n, e) < threshold_px).sum())
        if count > best_count:
            best, best_count = (n, e), count
    inliers = distance(*best) < threshold_px
    n, e = fit(data[inliers])
    return n, e, inliers


def rotation(angle_deg, shape):
    h, w = shape
    return cv2.getRotationMatrix2D((w / 2.0, h / 2.0), angle_deg, 1.0)


def apply(m, p):
    return p @ m[:, :2].T + m[:, 2]


def rectify(img_l, img_r, pl, pr, n):
    """Rotations that make both images' epipolar lines horizontal, then pollen3d's integer shift."""
    a, b, c, d = n  # a u' + b v' + c u + d v + e = 0
    # An epipolar line of the left image is c u + d v = const: direction (-d, c).
    angle_l = math.degrees(math.atan2(c, -d))
    angle_r = math.degrees(math.atan2(a, -b))
    ml, mr = rotation(angle_l, img_l.shape), rotation(angle_r, img_r.shape)
    ql, qr = apply(ml, pl), apply(mr, pr)
    # The two rotations may leave the images facing opposite ways: then turn the right one by 180.
    if np.corrcoef(ql[:, 0], qr[:, 0])[0, 1] < 0:
        angle_r += 180.0
        mr = rotation(angle_r, img_r.shape)
        qr = apply(mr, pr)
    shift = int(round(float(np.mean(ql[:, 1] - qr[:, 1]))))
    mr[1, 2] += shift
    qr[:, 1] += shift
    h, w = img_l.shape
    rl = cv2.warpAffine(img_l, ml, (w, h))
    rr = cv2.warpAffine(img_r, mr, (w, h))
    return rl, rr, ml, mr, ql, qr


def match(img_l, img_r):
    sift = cv2.SIFT_create(nfeatures=8000)
    kl, dl = sift.detectAndCompute(img_l, None)
    kr, dr = sift.detectAndCompute(img_r, None)
    pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(dl, dr, k=2)
    good = [m for m, s in pairs if m.distance < 0.8 * s.distance]
    pl = np.array([kl[m.queryIdx].pt for m in good], float)
    pr = np.array([kr[m.trainIdx].pt for m in good], float)
    return pl, pr


def dense_pair(img_l, img_r, cam_l, cam_r, rng, block):
    pl, pr = match(img_l, img_r)
    n, _, inliers = affine_fundamental(pl, pr, rng)
    rl, rr, ml, mr, ql, qr = rectify(img_l, img_r, pl[inliers], pr[inliers], n)
    disp_m = ql[:, 0] - qr[:, 0]
    lo, hi = np.percentile(disp_m, [0.5, 99.5])
    span = hi - lo
    min_disp = int(math.floor(lo - 0.2 * span - 8))
    num = int(math.ceil((hi + 0.2 * span + 8 - min_disp) / 16.0)) * 16
    sgbm = cv2.StereoSGBM_create(minDisparity=min_disp, numDisparities=num, blockSize=block,
                                 P1=8 * block * block, P2=32 * block * block)
    disp16 = sgbm.compute(rl, rr)
    invalid_value = (min_disp - 1) * 16
    cv2.filterSpeckles(disp16, invalid_value, 100, 32)
    valid = disp16 > invalid_value
    disp = cv2.bilateralFilter(disp16.astype(np.float32), 5, 16.0, 5.0) / 16.0
    # Pixels of the rectified left image inside both images.
    h, w = img_l.shape
    v, u = np.nonzero(valid)
    d = disp[v, u]
    r_left = np.stack([u, v], axis=1).astype(float)
    r_right = np.stack([u - d, v], axis=1).astype(float)
    to_l, to_r = cv2.invertAffineTransform(ml), cv2.invertAffineTransform(mr)
    p_left, p_right = apply(to_l, r_left), apply(to_r, r_right)
    inside = ((p_left >= 0) & (p_left <= [w - 1, h - 1])).all(1) & ((p_right >= 0) & (p_right <= [w - 1, h - 1])).all(1)
    p_left, p_right = p_left[inside], p_right[inside]
    # Linear least squares for X: [A_l; A_r] X = [p_l - b_l; p_r - b_r] (4 x 3, the same for all).
    a = np.vstack([cam_l[0], cam_r[0]])
    rhs = np.hstack([p_left - cam_l[1], p_right - cam_r[1]])
    x = np.linalg.lstsq(a, rhs.T, rcond=None)[0].T
    return x, len(pl), int(inliers.sum())


def step_heights(kind, x):
    out = []
    clear, ring = 2e-6, 6e-6
    for x0, x1, y0, y1, h in pads():
        px, py = x[:, 0], x[:, 1]
        inside = (px > x0 + clear) & (px < x1 - clear) & (py > y0 + clear) & (py < y1 - clear)
        dx = np.maximum(np.maximum(x0 - px, px - x1), 0)
        dy = np.maximum(np.maximum(y0 - py, py - y1), 0)
        outside = np.hypot(dx, dy)
        around = (outside > clear) & (outside < clear + ring) & (relief_height(kind, px, py) == 0) & \
                 (np.abs(px) < 0.5 * SIZE - clear)
        sel = inside | around
        if inside.sum() < 3 or around.sum() < 3:
            out.append((h, float("nan")))
            continue
        cx, cy = px[sel].mean(), py[sel].mean()
        m = np.stack([px[sel] - cx, py[sel] - cy, around[sel].astype(float), inside[sel].astype(float)], axis=1)
        coef = np.linalg.lstsq(m, x[sel, 2], rcond=None)[0]
        out.append((h, coef[3] - coef[2]))
    return out


def fit_sphere(p):
    """Rounds of algebraic fit + Gauss-Newton on the kept points, keeping 3 robust sigmas."""
    mean = p.mean(axis=0)
    q = p - mean
    keep = np.ones(len(q), bool)
    c, r, rms = np.zeros(3), 0.0, 0.0
    for _ in range(5):
        k = q[keep]
        a = np.hstack([2 * k, np.ones((len(k), 1))])
        s = np.linalg.lstsq(a, (k * k).sum(1), rcond=None)[0]
        c = s[:3]
        r = math.sqrt(max(s[3] + c @ c, 0))
        for _ in range(10):
            d = k - c
            n = np.linalg.norm(d, axis=1)
            j = np.hstack([-d / n[:, None], -np.ones((len(n), 1))])
            step = np.linalg.lstsq(j, -(n - r), rcond=None)[0]
            c, r = c + step[:3], r + step[3]
        e = np.abs(np.linalg.norm(q - c, axis=1) - r)
        keep = e <= 3 * 1.4826 * np.median(e)
        rms = math.sqrt(float(np.mean(e[keep] ** 2)))
    return r, int(keep.sum()), rms


def wall_angles(x):
    half, clear = GROOVE_W / 2, 1e-6
    out = []
    for side in (-1, 1):
        s = side * x[:, 0]
        sel = (s > clear) & (s < half - clear) & (np.abs(x[:, 1]) < 0.4 * SIZE)
        w = x[sel]
        if len(w) < 10:
            out.append(float("nan"))
            continue
        # Least-median start would be overkill here: the walls are clean planes; total LS.
        _, _, vt = np.linalg.svd(w - w.mean(axis=0), full_matrices=False)
        out.append(math.degrees(math.acos(min(1.0, abs(vt[-1][2])))))
    return out


def surface_distance(kind, x):
    px, py, pz = x[:, 0], x[:, 1], x[:, 2]
    h = relief_height(kind, px, py)
    e = 0.05e-6
    gx = (relief_height(kind, px + e, py) - relief_height(kind, px - e, py)) / (2 * e)
    gy = (relief_height(kind, px, py + e) - relief_height(kind, px, py - e)) / (2 * e)
    return np.abs(pz - h) / np.sqrt(1 + gx * gx + gy * gy)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("sim", help="output folder of semvis simulate (frames, camera.json, ground_truth.jsonl)")
    ap.add_argument("--kind", required=True, choices=["steps", "sphere", "groove"])
    ap.add_argument("--gap", type=int, default=1, help="pairs (i, i + gap)")
    ap.add_argument("--block", type=int, default=5, help="SGBM block size (odd)")
    ap.add_argument("--json", help="also write the numbers here")
    args = ap.parse_args()
    images, cameras, pixel_m = load_series(args.sim)
    rng = np.random.default_rng(1)
    clouds, lines = [], []
    for i in range(len(images) - args.gap):
        j = i + args.gap
        x, matches, inliers = dense_pair(images[i], images[j], cameras[i], cameras[j], rng, args.block)
        clouds.append(x)
        lines.append(f"pair {i}-{j}: {matches} matches, {inliers} affine-F inliers, {len(x)} dense points")
    x = np.vstack(clouds)
    # Gross mismatches (> 10 um off the truth) are counted, then left out of the accuracy figures.
    dist = surface_distance(args.kind, x)
    gross = dist > 10e-6
    x, dist = x[~gross], dist[~gross]
    size = float(np.linalg.norm(x.max(0) - x.min(0)))
    result = {"kind": args.kind, "points": int(len(x) + gross.sum()), "gross": int(gross.sum()),
              "mean_distance_m": float(dist.mean()), "median_distance_m": float(np.median(dist)),
              "object_size_m": size, "pairs": lines}
    rows = []
    if args.kind == "steps":
        result["steps"] = step_heights(args.kind, x)
        for h, m in result["steps"]:
            rows.append((f"pad {h * 1e6:.1f} um step height", f"{m * 1e6:.4f} um", f"{h * 1e6:.4f} um",
                         f"{100 * (m - h) / h:+.2f}% ({(m - h) * 1e9:+.1f} nm)"))
    if args.kind == "sphere":
        base = math.sqrt(SPHERE_R ** 2 - SPHERE_CZ ** 2)
        cap = x[np.hypot(x[:, 0], x[:, 1]) < 0.85 * base]
        r, n, rms = fit_sphere(cap)
        result["sphere_radius_m"] = r
        rows.append(("sphere radius", f"{r * 1e6:.3f} um ({n} points, rms {rms * 1e9:.0f} nm)",
                     f"{SPHERE_R * 1e6:.3f} um", f"{100 * (r - SPHERE_R) / SPHERE_R:+.2f}%"))
    if args.kind == "groove":
        result["wall_deg"] = wall_angles(x)
        for side, a in zip(("-x", "+x"), result["wall_deg"]):
            rows.append((f"wall angle ({side})", f"{a:.2f} deg", f"{GROOVE_DEG:.2f} deg", f"{a - GROOVE_DEG:+.2f} deg"))
    rows.append(("mean surface distance / object size", f"{dist.mean() * 1e9:.1f} nm / {size * 1e6:.1f} um", "0",
                 f"{100 * dist.mean() / size:.3f}%"))
    rows.append(("points (all pairs, no fusion)", f"{result['points']} ({result['gross']} over 10 um off, left out)", "-", "-"))
    print("| scenario | measure | pollen3d-style | truth | error |\n|---|---|---|---|---|")
    for r in rows:
        print(f"| {args.kind} | " + " | ".join(r) + " |")
    print()
    for l in lines:
        print("- " + l)
    if args.json:
        with open(args.json + ".tmp", "w") as f:
            json.dump(result, f, indent=1)
        os.replace(args.json + ".tmp", args.json)


if __name__ == "__main__":
    main()
