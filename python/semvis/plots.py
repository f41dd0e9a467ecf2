"""Figures of semvis's outputs, drawn with matplotlib (Agg canvas, no pyplot, no display).

Run as a script by `semvis plot`, `semvis force` and `semvis reconstruct`'s report:

    /usr/bin/python3 python/semvis/plots.py --kind KIND INPUT... [--truth GT.jsonl] -o OUT.png

or imported (`semvis.plots`): `make_figure(kind, inputs, truth=None)` returns the Figure and
`write_figure(figure, path)` saves it atomically. Kinds and their inputs (the files the CLI
writes; field names as there):

  poses        POSES.jsonl of `semvis track` / `semvis live`: x, y, z (um) and the rotation
               vector (deg) of every body against frame (or time "t_s" when every line has
               it), +-2 sigma bands from the body-frame "covariance" (6x6 [v w] for SE(3),
               3x3 [v1 v2 w] for SE(2)); with --truth (ground_truth.jsonl of `semvis simulate`),
               or the "truth" of each line (`semvis live`), the truth and a second column with
               the error estimate - truth.
  rates        FRAMES.jsonl of `semvis live` (thesis Fig. 4.12): measured, estimated and
               target rate (Hz) against time (s); full-frame and coarse scans, faults and
               events (lost, searching, reacquired, ...) marked.
  trajectory   one or more POSES.jsonl of `semvis live` (Fig. 4.11): the camera x-y path
               (um) of every body's model origin, ok poses only, one colour per file; the
               truth ("truth" pose of each line) dashed.
  force        force.json of `semvis force` (Fig. 4.17): force (nN) against elongation (um)
               with 1-sigma bars, the York line and its 90% confidence band; the residuals.
  reprojection reprojection_errors.json of the report (Fig. 5.15): histogram (px), rms marked.
  matches      matches.json of the report (Fig. 5.14): points per frame, points shared by
               consecutive frames.

Bad input (a missing file, no rows, a field missing or not a number) raises InputError; the
script prints its one line, naming the file and the problem, and exits 2. Without numpy or
matplotlib the script exits 3 (the CLI then draws its plain raster figure).
"""

import argparse
import json
import math
import os
import sys
import tempfile

try:
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
except ImportError as error:  # the C++ callers fall back to their raster figures
    if __name__ == "__main__":
        print(f"plots.py: needs numpy and matplotlib: {error}", file=sys.stderr)
        sys.exit(3)
    raise

KINDS = ("poses", "rates", "trajectory", "force", "reprojection", "matches")
COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")
UM_PER_M = 1e6
DEG_PER_RAD = 180.0 / math.pi
NN_PER_N = 1e9


class InputError(Exception):
    """One line naming the input file (and line) and the problem."""


# ----------------------------------------------------------------------------- reading


def read_json_lines(path):
    """[(where, dict)] of a JSON-lines file; blank lines skipped; at least one row."""
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.readlines()
    except OSError as e:
        raise InputError(f"{path}: cannot open ({e.strerror})") from None
    rows = []
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        where = f"{path}:{number}"
        try:
            row = json.loads(line)
        except ValueError:
            raise InputError(f"{where}: not a JSON line") from None
        if not isinstance(row, dict):
            raise InputError(f"{where}: expected a JSON object")
        rows.append((where, row))
    if not rows:
        raise InputError(f"{path}: no rows")
    return rows


def read_json(path):
    try:
        with open(path, encoding="utf-8") as f:
            document = json.load(f)
    except OSError as e:
        raise InputError(f"{path}: cannot open ({e.strerror})") from None
    except ValueError as e:
        raise InputError(f"{path}: not JSON ({e})") from None
    if not isinstance(document, dict):
        raise InputError(f"{path}: expected a JSON object")
    return document


def number(row, key, where):
    value = row.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f'{where}: expected a number "{key}"')
    if not math.isfinite(value):
        raise InputError(f'{where}: "{key}" is not finite')
    return float(value)


def number_list(row, key, where, length=None):
    values = row.get(key)
    if not isinstance(values, list) or (length is not None and len(values) != length):
        size = f"{length} " if length is not None else ""
        raise InputError(f'{where}: expected a list of {size}numbers "{key}"')
    out = np.array([number({"v": v}, "v", f"{where}: {key}") for v in values], dtype=float)
    return out


def matrix(value, where, key):
    try:
        m = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f'{where}: "{key}" is not a matrix of numbers') from None
    if m.ndim != 2 or not np.all(np.isfinite(m)):
        raise InputError(f'{where}: "{key}" is not a finite matrix')
    return m


def hat(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def so3_exp(w):
    theta = np.linalg.norm(w)
    K = hat(w)
    if theta < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + math.sin(theta) / theta * K + (1 - math.cos(theta)) / theta**2 * K @ K


def so3_log(R):
    """Rotation vector (rad) of R, angle in [0, pi]."""
    c = max(-1.0, min(1.0, 0.5 * (np.trace(R) - 1.0)))
    theta = math.acos(c)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-9:
        return 0.5 * v
    if math.pi - theta < 1e-6:  # near pi: the axis from the symmetric part
        B = 0.5 * (R + np.eye(3))
        axis = np.sqrt(np.maximum(np.diag(B), 0.0))
        k = int(np.argmax(axis))
        axis = B[k] / axis[k]
        return theta * axis / np.linalg.norm(axis)
    return theta / (2 * math.sin(theta)) * v


def inverse_jacobian(phi, right):
    """J_r^-1(phi) (right) or J_l^-1(phi) of SO(3): d Log(Exp(phi) Exp(d)) = J_r^-1 d."""
    theta = np.linalg.norm(phi)
    K = hat(phi if right else -phi)
    if theta < 1e-9:
        return np.eye(3) - 0.5 * K
    # J_r^-1 = I + K/2 + (1/theta^2 - (1 + cos)/(2 theta sin)) K^2 with K = [phi]x, J_l(phi) = J_r(-phi)
    c = 1.0 / theta**2 - (1 + math.cos(theta)) / (2 * theta * math.sin(theta))
    return np.eye(3) + 0.5 * K + c * K @ K


def pose(row, where):
    """(R, t) of {"rotation": 3x3 | "rotation_vector": [3], "translation": [3]} (camera_json.h)."""
    if "rotation" in row:
        R = matrix(row["rotation"], where, "rotation")
        if R.shape != (3, 3):
            raise InputError(f'{where}: "rotation" is not 3x3')
    elif "rotation_vector" in row:
        R = so3_exp(number_list(row, "rotation_vector", where, 3))
    else:
        raise InputError(f'{where}: expected "rotation" or "rotation_vector"')
    return R, number_list(row, "translation", where, 3)


def pose_sigmas(R, r, covariance, where):
    """1-sigma of camera-frame translation (m) and rotation vector r (rad) from the body-frame
    twist covariance (H <- H Exp(xi), tracker.h / force_sensing.h): SE(3) 6x6 [v w]:
    dt = R v, dr = J_r^-1(r) w; SE(2) 3x3 [v1 v2 w]: dt_xy = R_z(theta) v, the rotation a left
    increment w about camera z, dr = J_l^-1(r) e_z w."""
    C = matrix(covariance, where, "covariance")
    if C.shape == (6, 6):
        Ct = R @ C[:3, :3] @ R.T
        J = inverse_jacobian(r, right=True)
        Cr = J @ C[3:, 3:] @ J.T
    elif C.shape == (3, 3):
        theta = math.atan2(R[1, 0], R[0, 0])
        Rz = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
        Ct = np.zeros((3, 3))
        Ct[:2, :2] = Rz @ C[:2, :2] @ Rz.T
        g = inverse_jacobian(r, right=False) @ np.array([0.0, 0.0, 1.0])
        Cr = np.outer(g, g) * C[2, 2]
    else:
        raise InputError(f'{where}: "covariance" is {C.shape[0]}x{C.shape[1]}, expected 6x6 or 3x3')
    return np.sqrt(np.maximum(np.diag(Ct), 0.0)), np.sqrt(np.maximum(np.diag(Cr), 0.0))


def body_index(row, where):
    body = row.get("body")
    if isinstance(body, bool) or not isinstance(body, int):
        raise InputError(f'{where}: expected an integer "body"')
    return body


class Track:
    """One body's poses: abscissa, values (x y z um, rx ry rz deg), sigmas (nan: unknown), ok."""

    def __init__(self):
        self.frame, self.time, self.values, self.sigmas, self.ok = [], [], [], [], []

    def arrays(self):
        return (np.array(self.frame), np.array(self.time), np.array(self.values).reshape(-1, 6),
                np.array(self.sigmas).reshape(-1, 6), np.array(self.ok, dtype=bool))


def pose_values(R, t):
    r = so3_log(R)
    return np.concatenate([t * UM_PER_M, r * DEG_PER_RAD]), r


def read_poses(path):
    """({body: Track}, embedded truth) of POSES.jsonl (TrackLineJson of tracker_io.h, plus "t_s"
    and the simulator's "truth" pose from `semvis live`); the truth as read_ground_truth's."""
    tracks, embedded = {}, {}
    for where, row in read_json_lines(path):
        body = body_index(row, where)
        frame = number(row, "frame", where)
        R, t = pose(row, where)
        values, r = pose_values(R, t)
        sigmas = np.full(6, np.nan)
        if "covariance" in row:
            st, sr = pose_sigmas(R, r, row["covariance"], where)
            sigmas = np.concatenate([st * UM_PER_M, sr * DEG_PER_RAD])
        status = row.get("status", "ok")
        if status not in ("ok", "lost"):
            raise InputError(f'{where}: "status" is {status!r}, expected "ok" or "lost"')
        track = tracks.setdefault(body, Track())
        track.frame.append(frame)
        track.time.append(number(row, "t_s", where) if "t_s" in row else np.nan)
        track.values.append(values)
        track.sigmas.append(sigmas)
        track.ok.append(status == "ok")
        if isinstance(row.get("truth"), dict):
            true_values = pose_values(*pose(row["truth"], f"{where}: truth"))[0]
            embedded.setdefault(body, {})[frame] = (track.time[-1], true_values)
    return tracks, embedded


def read_ground_truth(path):
    """(names, {body index: {frame: (time_s, values)}}) of ground_truth.jsonl (`semvis simulate`):
    bodies by name, indexed in order of first appearance, as `semvis track` does."""
    names, truth = [], {}
    for where, row in read_json_lines(path):
        name = row.get("body")
        if not isinstance(name, str):
            raise InputError(f'{where}: expected a string "body"')
        if name not in names:
            names.append(name)
        frame = number(row, "frame", where)
        if not isinstance(row.get("pose"), dict):
            raise InputError(f'{where}: expected an object "pose"')
        R, t = pose(row["pose"], f"{where}: pose")
        time_s = number(row, "time_s", where) if "time_s" in row else np.nan
        truth.setdefault(names.index(name), {})[frame] = (time_s, pose_values(R, t)[0])
    return names, truth


# ----------------------------------------------------------------------------- figures

POSE_LABELS = ("x (um)", "y (um)", "z (um)", "rx (deg)", "ry (deg)", "rz (deg)")


def new_figure(width_in, height_in):
    figure = Figure(figsize=(width_in, height_in), dpi=100, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def plain_numbers(ax):
    """Tick labels as plain numbers (z at 5e4 um reads 49975, not +4.997e4 and 0.5)."""
    ax.ticklabel_format(axis="y", useOffset=False, style="plain")


def poses_figure(inputs, truth_path=None):
    path = only_input("poses", "POSES.jsonl", inputs)
    tracks, embedded = read_poses(path)
    names, truth = read_ground_truth(truth_path) if truth_path else ([], embedded)
    for body in truth:
        if body not in tracks:
            raise InputError(f"{truth_path}: body {body} ({names[body]}) is not in {path}")
    use_time = all(not np.isnan(t) for tr in tracks.values() for t in tr.time)
    x_label = "time (s)" if use_time else "frame"
    columns = 2 if truth else 1
    figure = new_figure(7.0 * columns, 12.0)
    grid = figure.add_gridspec(7, columns, height_ratios=(0.55, 1, 1, 1, 1, 1, 1))
    axes = np.empty((6, columns), dtype=object)
    for k in range(6):
        for c in range(columns):
            axes[k, c] = figure.add_subplot(grid[k + 1, c], sharex=axes[0, 0] if k or c else None)
    legend_axes = figure.add_subplot(grid[0, :])
    title = "tracked pose of every body (camera_from_model)"
    if truth:
        title += "; left: estimate and truth, right: error with the estimate's ±2σ"
    figure.suptitle(f"{title}\n{short_name(path)}")
    panel_lines = [[[] for _ in range(columns)] for _ in range(6)]
    panel_sigmas = [[] for _ in range(6)]
    for body in sorted(tracks):
        frame, time, values, sigmas, ok = tracks[body].arrays()
        x = time if use_time else frame
        colour = COLOURS[body % len(COLOURS)]
        name = f"body {body}" + (f" ({names[body]})" if body < len(names) else "")
        gt = truth.get(body, {})
        has_gt = np.array([f in gt for f in frame])
        gt_values = np.array([gt[f][1] if f in gt else np.full(6, np.nan) for f in frame])
        for k in range(6):
            ax = axes[k, 0]
            ax.plot(x[ok], values[ok, k], "-", color=colour, lw=1.4, label=f"{name} estimate")
            panel_lines[k][0].append(values[:, k])
            panel_sigmas[k].append(sigmas[ok, k])
            if np.any(~ok):
                ax.plot(x[~ok], values[~ok, k], "x", color=colour, ms=7, label=f"{name} lost")
            band = ok & np.isfinite(sigmas[:, k])
            if np.any(band):
                ax.fill_between(x[band], values[band, k] - 2 * sigmas[band, k],
                                values[band, k] + 2 * sigmas[band, k], color=colour, alpha=0.2,
                                lw=0, label=f"{name} ±2σ (pose covariance)")
            if np.any(has_gt):
                ax.plot(x[has_gt], gt_values[has_gt, k], "--", color="black", lw=1.0,
                        dashes=(4, 3), label="truth (every body)" if body == min(truth) else None)
                error = values[:, k] - gt_values[:, k]
                panel_lines[k][0].append(gt_values[has_gt, k])
                panel_lines[k][1].append(error[ok & has_gt])
                err_ax = axes[k, 1]
                sel = ok & has_gt
                err_ax.plot(x[sel], error[sel], "-o", color=colour, ms=3, lw=1.2,
                            label=f"{name} estimate - truth")
                band = sel & np.isfinite(sigmas[:, k])
                if np.any(band):
                    err_ax.fill_between(x[band], -2 * sigmas[band, k], 2 * sigmas[band, k],
                                        color=colour, alpha=0.15, lw=0,
                                        label=f"{name} ±2σ (pose covariance)")
    for k in range(6):
        for c in range(columns):
            focus_on_data(axes[k, c], panel_lines[k][c], panel_sigmas[k])
        axes[k, 0].set_ylabel(POSE_LABELS[k])
        plain_numbers(axes[k, 0])
        axes[k, 0].grid(True, alpha=0.3)
        if truth:
            name, unit = POSE_LABELS[k].split(" ")
            axes[k, 1].set_ylabel(f"error {name} {unit}")
            axes[k, 1].axhline(0.0, color="black", lw=0.8)
            axes[k, 1].grid(True, alpha=0.3)
    for c in range(columns):
        axes[5, c].set_xlabel(x_label)
        for k in range(5):
            axes[k, c].tick_params(labelbottom=False)
    axes[0, 0].set_title("estimate" + (" and truth" if truth else ""), fontsize=10)
    if truth:
        axes[0, 1].set_title("error: estimate - truth", fontsize=10)
    legend_from(legend_axes, axes[0, 0], axes[0, 1] if truth else None)
    return figure


def focus_on_data(ax, lines, sigmas):
    """y limits from the lines (estimate, truth or error) widened by the median 2-sigma: a frame
    whose pose is poorly determined (a band of 100s of um) would otherwise flatten every line;
    such bands are clipped at the axes."""
    y = np.concatenate([np.ravel(v) for v in lines]) if lines else np.array([])
    y = y[np.isfinite(y)]
    if y.size == 0:
        return
    s = np.concatenate([np.ravel(v) for v in sigmas]) if sigmas else np.array([])
    s = s[np.isfinite(s)]
    reach = 2.0 * float(np.median(s)) if s.size else 0.0
    lo, hi = float(y.min()) - reach, float(y.max()) + reach
    pad = 0.08 * (hi - lo) if hi > lo else 0.05 * max(abs(hi), 1e-6)
    ax.set_ylim(lo - pad, hi + pad)


def short_name(path):
    """The last two parts of a path ("live_roi/frames.jsonl"): what names a run in a title."""
    parts = os.path.normpath(path).split(os.sep)
    return os.path.join(*parts[-2:]) if len(parts) >= 2 and parts[-2] else parts[-1]


def only_input(kind, what, inputs):
    if len(inputs) != 1:
        raise InputError(f"--kind {kind} takes one {what}, got {len(inputs)} inputs")
    return inputs[0]


def legend_from(legend_axes, *axes_list):
    """One legend for the figure in `legend_axes` (its frame hidden), from the labelled artists
    of `axes_list`."""
    handles, labels = [], []
    for ax in axes_list:
        if ax is None:
            continue
        for h, l in zip(*ax.get_legend_handles_labels()):
            if l not in labels:
                handles.append(h)
                labels.append(l)
    legend_axes.axis("off")
    legend_axes.legend(handles, labels, loc="center", ncol=min(3, len(labels)), fontsize=9)


EVENT_COLOURS = {"lost": "#d62728", "searching": "#ff7f0e", "reacquired": "#2ca02c",
                 "recovered": "#17becf", "rescan": "#9467bd"}


def rates_figure(inputs, truth_path=None):
    path = only_input("rates", "FRAMES.jsonl", inputs)
    rows = read_json_lines(path)
    t = np.array([number(r, "t_s", w) for w, r in rows])
    measured = np.array([number(r, "measured_hz", w) for w, r in rows])
    estimated = np.array([number(r, "estimated_hz", w) for w, r in rows])
    target = np.array([number(r, "target_hz", w) for w, r in rows])
    kinds = np.array([str(r.get("kind", "")) for _, r in rows])
    figure = new_figure(10.0, 5.5)
    ax = figure.subplots()
    figure.suptitle(f"frame rate of every scan of the live loop (thesis Fig. 4.12)\n{short_name(path)}")
    ax.plot(t, measured, "-o", color=COLOURS[0], ms=3, lw=1.2,
            label="measured: 1 / cycle (scan start to the next scan's start)")
    ax.plot(t, estimated, "-", color=COLOURS[4], lw=1.0, alpha=0.9,
            label="estimated: 1 / the planned scan's estimated duration")
    if np.any(target > 0):
        goal = np.where(target > 0, target, np.nan)
        ax.step(t, goal, where="post", color="grey", lw=1.5, ls="--", label="target")
    for kind, marker in (("full", "s"), ("coarse", "^")):
        sel = kinds == kind
        if np.any(sel) and not np.all(sel):
            ax.plot(t[sel], measured[sel], marker, mfc="none", mec="black", ms=8, ls="none",
                    label=f"{kind} scan")
    faults = np.array(["fault" in r for _, r in rows])
    if np.any(faults):
        ax.plot(t[faults], measured[faults], "x", color="black", ms=8, ls="none",
                label="scan fault")
    seen = set()
    for (where, row), time in zip(rows, t):
        event = row.get("event")
        if not event:
            continue
        colour = EVENT_COLOURS.get(event, "black")
        ax.axvline(time, color=colour, lw=1.0, alpha=0.7,
                   label=f"event: {event}" if event not in seen else None)
        seen.add(event)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("frame rate (Hz)")
    ax.set_ylim(bottom=0)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=9)
    return figure


def trajectory_figure(inputs, truth_path=None):
    if not inputs:
        raise InputError("--kind trajectory takes one or more POSES.jsonl")
    figure = new_figure(10.0, 6.5)
    ax = figure.subplots()
    figure.suptitle("tracked x-y path of every body's model origin (thesis Fig. 4.11)\n"
                    "ok poses only; camera frame, y down as in the image")
    truths = {}  # body: {t_s: (x, y) um}, from every run (each saw the same motion)
    for f, path in enumerate(inputs):
        rows = read_json_lines(path)
        run = os.path.basename(os.path.dirname(os.path.abspath(path))) or path
        paths = {}
        for where, row in rows:
            body = body_index(row, where)
            if isinstance(row.get("truth"), dict):
                time = number(row, "t_s", where) if "t_s" in row else number(row, "frame", where)
                xy = pose(row["truth"], f"{where}: truth")[1][:2] * UM_PER_M
                truths.setdefault(body, {})[time] = xy
            if row.get("status", "ok") == "ok":
                paths.setdefault(body, []).append(pose(row, where)[1][:2] * UM_PER_M)
        if not paths:
            raise InputError(f"{path}: no ok poses")
        colour = COLOURS[f % len(COLOURS)]
        for body, points in sorted(paths.items()):
            p = np.array(points)
            ax.plot(p[:, 0], p[:, 1], "-o" if body % 2 == 0 else ":s", color=colour, ms=3, lw=1.3,
                    label=f"{run}: body {body} estimate")
    drawn = []
    for body, samples in sorted(truths.items()):
        p = np.array([samples[t] for t in sorted(samples)])
        same = [b for b, q in drawn if q.shape == p.shape and np.allclose(q, p, atol=1e-6)]
        if same:  # bodies with one model origin (a gripper's arms) share the truth's path
            continue
        bodies = [b for b, q in truths.items() if b >= body and len(q) == len(samples)
                  and np.allclose(np.array([q[t] for t in sorted(q)]), p, atol=1e-6)]
        drawn.append((body, p))
        ax.plot(p[:, 0], p[:, 1], "--", color="black", lw=1.2,
                label=f"truth: bod{'ies' if len(bodies) > 1 else 'y'} {', '.join(map(str, bodies))}")
    ax.invert_yaxis()
    ax.set_xlabel("x (um, camera frame)")
    ax.set_ylabel("y (um, camera frame; down in the image)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=9, loc="best")
    return figure


def force_figure(inputs, truth_path=None):
    path = only_input("force", "force.json", inputs)
    doc = read_json(path)
    samples = doc.get("samples")
    if not isinstance(samples, list) or not samples:
        raise InputError(f'{path}: expected a non-empty list "samples"')
    line = doc.get("line")
    if not isinstance(line, dict):
        raise InputError(f'{path}: expected an object "line" (the fit\'s band parameters)')
    where_line = f"{path}: line"
    slope = number(doc, "stiffness_n_per_m", path)
    offset = number(doc, "offset_n", path)
    ci = number_list(doc, "ci90", path, 2)
    k_c = number(doc, "cantilever_stiffness_n_per_m", path)
    s_b = number(line, "slope_sigma_n_per_m", where_line)
    s_a = number(line, "intercept_sigma_n", where_line)
    c_ab = number(line, "slope_intercept_covariance", where_line)
    t_q = number(line, "t_quantile", where_line)
    scale = number(line, "error_scale", where_line)

    def band(e_m):  # LineFit::BandHalfWidth: t sqrt(scale (var a + 2 e cov + e^2 var b)), N
        return t_q * np.sqrt(np.maximum(0.0, s_a**2 + 2 * e_m * c_ab + e_m**2 * s_b**2) * scale)

    cols = {k: [] for k in ("elongation_m", "elongation_sigma_m", "force_n", "force_sigma_n")}
    cov = []
    for i, s in enumerate(samples):
        where = f"{path}: samples[{i}]"
        if not isinstance(s, dict):
            raise InputError(f"{where}: expected an object")
        for k in cols:
            cols[k].append(number(s, k, where))
        cov.append(number(s, "force_elongation_covariance_n_m", where)
                   if "force_elongation_covariance_n_m" in s else 0.0)
    e, se, F, sF = (np.array(cols[k]) for k in cols)
    cov = np.array(cov)
    e_um, se_um, F_nn, sF_nn = e * UM_PER_M, se * UM_PER_M, F * NN_PER_N, sF * NN_PER_N
    pad = 0.05 * max(np.ptp(e), 1e-9)
    grid = np.linspace(e.min() - pad, e.max() + pad, 200)
    fit = slope * grid + offset
    residual = F - (slope * e + offset)
    # The residual's own sigma: var F + b^2 var e - 2 b cov(F, e) (force_command.cc).
    s_res = np.sqrt(np.maximum(0.0, sF**2 + slope**2 * se**2 - 2 * slope * cov))

    figure = new_figure(9.0, 9.0)
    top, bottom = figure.subplots(2, 1, sharex=True, height_ratios=(2.2, 1.0))
    figure.suptitle(f"spring load curve (thesis sec. 4.9.1): k_s = {slope:.5g} N/m, "
                    f"90% CI [{ci[0]:.5g}, {ci[1]:.5g}] N/m\n{len(samples)} frames, "
                    f"cantilever k_c = {k_c:.4g} N/m, offset F0 = {offset * NN_PER_N:.3g} nN")
    top.fill_between(grid * UM_PER_M, (fit - band(grid)) * NN_PER_N, (fit + band(grid)) * NN_PER_N,
                     color=COLOURS[1], alpha=0.25, lw=0, label="90% confidence band of the line")
    top.errorbar(e_um, F_nn, xerr=se_um, yerr=sF_nn, fmt="o", ms=4, color=COLOURS[0],
                 ecolor="grey", elinewidth=0.8, label="frames (bars: 1 sigma from the pose covariances)")
    top.plot(grid * UM_PER_M, fit * NN_PER_N, "-", color=COLOURS[1], lw=1.5,
             label="F = k_s e + F0 (York fit, errors in both)")
    top.set_ylabel("force F = k_c deflection (nN)")
    top.grid(True, alpha=0.3)
    top.legend(loc="upper left", fontsize=9)
    bottom.fill_between(grid * UM_PER_M, -band(grid) * NN_PER_N, band(grid) * NN_PER_N,
                        color=COLOURS[1], alpha=0.25, lw=0, label="90% band of the line")
    bottom.errorbar(e_um, residual * NN_PER_N, yerr=s_res * NN_PER_N, fmt="o", ms=4,
                    color=COLOURS[0], ecolor="grey", elinewidth=0.8,
                    label="residual (bar: 1 sigma)")
    bottom.axhline(0.0, color=COLOURS[1], lw=1.2)
    reach = float(np.max(np.abs(residual) + s_res)) * NN_PER_N
    bottom.set_ylim(-1.15 * reach, 1.6 * reach)  # head room for the legend
    bottom.set_xlabel("spring elongation e (um)")
    bottom.set_ylabel("F - (k_s e + F0) (nN)")
    bottom.grid(True, alpha=0.3)
    bottom.legend(loc="upper left", fontsize=9, ncol=2)
    return figure


def reprojection_figure(inputs, truth_path=None):
    path = only_input("reprojection", "reprojection_errors.json", inputs)
    doc = read_json(path)
    errors = number_list(doc, "errors_px", path)
    if errors.size == 0:
        raise InputError(f'{path}: "errors_px" is empty')
    per_observation = bool(doc.get("per_observation", True))
    bins = int(doc.get("bins", 40))
    top = float(np.quantile(errors, 0.995)) if errors.size > 1 else float(errors[0])
    if not top > 0:
        top = 1.0
    rms = float(np.sqrt(np.mean(errors**2)))
    median = float(np.median(errors))
    what = "observation" if per_observation else "point (its rms over its observations)"
    figure = new_figure(9.0, 5.5)
    ax = figure.subplots()
    figure.suptitle(f"reprojection error of every {what} (thesis Fig. 5.15)\n{short_name(os.path.dirname(os.path.abspath(path)))}")
    # The last bin holds everything beyond the 99.5th percentile.
    ax.hist(np.minimum(errors, top), bins=bins, range=(0.0, top), color=COLOURS[0],
            label=f"{errors.size} {'observations' if per_observation else 'points'} "
                  f"(last bin: >= {top * (bins - 1) / bins:.2f} px)")
    ax.axvline(rms, color=COLOURS[1], lw=1.8, label=f"rms {rms:.3f} px")
    ax.axvline(median, color=COLOURS[2], lw=1.5, ls="--", label=f"median {median:.3f} px")
    ax.set_xlabel("reprojection error (px)")
    ax.set_ylabel("count")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=9)
    return figure


def matches_figure(inputs, truth_path=None):
    path = only_input("matches", "matches.json", inputs)
    doc = read_json(path)
    per_frame = number_list(doc, "per_frame", path)
    per_pair = number_list(doc, "per_pair", path)
    if per_frame.size == 0:
        raise InputError(f'{path}: "per_frame" is empty')
    figure = new_figure(9.0, 7.0)
    top, bottom = figure.subplots(2, 1)
    figure.suptitle("matched points of the series (thesis Fig. 5.14)\n"
                    f"{doc.get('title', '')}, {short_name(os.path.dirname(os.path.abspath(path)))}")
    top.bar(np.arange(per_frame.size), per_frame, color=COLOURS[0],
            label=f"points observed in the frame (mean {per_frame.mean():.0f})")
    top.set_xlabel("frame")
    top.set_ylabel("points")
    top.legend(loc="upper right", fontsize=9)
    pairs = np.arange(per_pair.size)
    bottom.bar(pairs, per_pair, color=COLOURS[2],
               label="points observed in both frames f and f + 1"
               + (f" (mean {per_pair.mean():.0f})" if per_pair.size else ""))
    bottom.set_xlabel("frame pair (f, f + 1), by f")
    bottom.set_ylabel("points")
    bottom.legend(loc="upper right", fontsize=9)
    for ax, counts in ((top, per_frame), (bottom, per_pair)):
        ax.grid(True, axis="y", alpha=0.3)
        ax.set_ylim(0, 1.3 * max(1.0, float(counts.max()) if counts.size else 1.0))  # room for the legend
        ax.xaxis.get_major_locator().set_params(integer=True)
    return figure


FIGURES = {"poses": poses_figure, "rates": rates_figure, "trajectory": trajectory_figure,
           "force": force_figure, "reprojection": reprojection_figure, "matches": matches_figure}


def make_figure(kind, inputs, truth=None):
    """The Figure of `kind` (KINDS) from the input paths; raises InputError on bad input."""
    if kind not in FIGURES:
        raise InputError(f"unknown kind {kind!r}; one of {', '.join(KINDS)}")
    if truth is not None and kind != "poses":
        raise InputError(f"--truth is for --kind poses, not {kind}")
    return FIGURES[kind](list(inputs), truth)


def write_figure(figure, path):
    """Saves `figure` as PNG to `path` atomically: a temporary file in the same folder, renamed."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, temp = tempfile.mkstemp(prefix=".plot-", suffix=".png", dir=folder)
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)  # mkstemp's 0600 would hide the figure from other users
    try:
        with os.fdopen(fd, "wb") as f:
            figure.savefig(f, format="png", dpi=figure.dpi)
        os.replace(temp, path)
    except BaseException:
        if os.path.exists(temp):
            os.remove(temp)
        raise


def main(argv=None):
    parser = argparse.ArgumentParser(description="Draw a figure of semvis's outputs (PNG).")
    parser.add_argument("--kind", required=True, choices=KINDS)
    parser.add_argument("inputs", nargs="+", help="the input file(s) of the kind")
    parser.add_argument("--truth", help="poses: ground_truth.jsonl of semvis simulate")
    parser.add_argument("-o", "--output", required=True, help="PNG file to write")
    args = parser.parse_args(argv)
    try:
        figure = make_figure(args.kind, args.inputs, args.truth)
    except InputError as e:
        print(f"plots.py: {e}", file=sys.stderr)
        return 2
    try:
        write_figure(figure, args.output)
    except OSError as e:
        print(f"plots.py: {args.output}: cannot write ({e.strerror or e})", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
