"""python/semvis/plots.py: every kind from small fixture inputs, checked on the Figure it returns
(labels with units, legend entries, the plotted numbers against the inputs), the script's PNG and
its bad-input lines (exit 2). Run by ctest as python/plots (/usr/bin/python3 -m pytest)."""

import importlib.util
import json
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

SCRIPT = os.path.join(os.path.dirname(__file__), "..", "semvis", "plots.py")
_spec = importlib.util.spec_from_file_location("semvis_plots", SCRIPT)
plots = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(plots)

UNIT = re.compile(r"\((um|deg|s|Hz|nN|px)[,)]")  # "x (um)", "y (um, camera frame)"


def write_lines(path, rows):
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return str(path)


def rot_z(angle):
    c, s = math.cos(angle), math.sin(angle)
    return [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]


def legend_texts(figure):
    texts = []
    for ax in figure.axes:
        legend = ax.get_legend()
        if legend is not None:
            texts += [t.get_text() for t in legend.get_texts()]
    return texts


def labelled_axes(figure):
    """Axes that show data (not the legend-only axes)."""
    return [ax for ax in figure.axes if ax.axison]


def check_labels(figure):
    for ax in labelled_axes(figure):
        assert UNIT.search(ax.get_ylabel()) or ax.get_ylabel() in ("count", "points"), ax.get_ylabel()
        if ax.get_xlabel() not in ("", "frame", "frame pair (f, f + 1), by f"):
            assert UNIT.search(ax.get_xlabel()), ax.get_xlabel()
    assert figure._suptitle is not None and figure._suptitle.get_text()
    assert legend_texts(figure)


def line_with_label(ax, label):
    lines = [l for l in ax.get_lines() if l.get_label() == label]
    assert len(lines) == 1, [l.get_label() for l in ax.get_lines()]
    return lines[0]


def band_extent(collection):
    """(x, lower, upper) of a fill_between band (its polygon's vertices)."""
    v = collection.get_paths()[0].vertices
    n = (len(v) - 3) // 2
    a, b = v[1:n + 1, 1], v[n + 2:2 * n + 2, 1][::-1]
    return v[1:n + 1, 0], np.minimum(a, b), np.maximum(a, b)


# ----------------------------------------------------------------------------- poses


@pytest.fixture
def poses_files(tmp_path):
    """2 bodies x 4 frames. Body 0: R = R_z(0.3 f), covariance diag; body 1 lost at frame 2."""
    var = [1e-14, 4e-14, 9e-12, 1e-6, 4e-6, 2.5e-5]  # m^2, rad^2: sigmas 0.1, 0.2, 3 um; ...
    poses, truth = [], []
    for f in range(4):
        for b in range(2):
            angle = 0.3 * f + 0.1 * b
            t = [1e-6 * (10 * f + b), -2e-4 + 1e-7 * f, 0.05 + 1e-6 * b]
            poses.append({"frame": f, "body": b, "rotation": rot_z(angle), "translation": t,
                          "covariance": np.diag(var).tolist(), "status": "lost" if (b, f) == (1, 2) else "ok"})
            truth.append({"frame": f, "body": ["left", "right"][b], "time_s": 0.1 * f,
                          "pose": {"rotation": rot_z(angle + 0.01),
                                   "translation": [t[0] + 5e-7, t[1], t[2]]}})
    return write_lines(tmp_path / "poses.jsonl", poses), write_lines(tmp_path / "gt.jsonl", truth), var


def test_poses_with_truth_plots_the_files_numbers(poses_files):
    poses, truth, var = poses_files
    figure = plots.make_figure("poses", [poses], truth)
    check_labels(figure)
    axes = labelled_axes(figure)
    assert len(axes) == 12  # 6 quantities x (value, error)
    value_axes = [ax for ax in axes if not ax.get_ylabel().startswith("error")]
    error_axes = [ax for ax in axes if ax.get_ylabel().startswith("error")]
    assert [ax.get_ylabel() for ax in value_axes] == list(plots.POSE_LABELS)
    assert value_axes[-1].get_xlabel() == "frame" and error_axes[-1].get_xlabel() == "frame"
    texts = legend_texts(figure)
    for expected in ("body 0 (left) estimate", "truth (every body)", "body 1 (right) lost",
                     "body 0 (left) ±2σ (pose covariance)", "body 1 (right) estimate - truth"):
        assert expected in texts, texts

    x_ax, rz_ax = value_axes[0], value_axes[5]
    truth_x = line_with_label(x_ax, "truth (every body)").get_ydata()
    np.testing.assert_allclose(truth_x, [10 * f + 0.5 for f in range(4)], atol=1e-9)  # um
    estimate = line_with_label(x_ax, "body 0 (left) estimate")
    np.testing.assert_allclose(estimate.get_xdata(), [0, 1, 2, 3])
    np.testing.assert_allclose(estimate.get_ydata(), [10 * f for f in range(4)], atol=1e-9)
    # rz of the rotation vector, deg; the error against the truth's +0.01 rad
    np.testing.assert_allclose(line_with_label(rz_ax, "body 0 (left) estimate").get_ydata(),
                               [math.degrees(0.3 * f) for f in range(4)], atol=1e-9)
    np.testing.assert_allclose(line_with_label(error_axes[5], "body 0 (left) estimate - truth").get_ydata(),
                               [-math.degrees(0.01)] * 4, atol=1e-9)
    np.testing.assert_allclose(line_with_label(error_axes[0], "body 0 (left) estimate - truth").get_ydata(),
                               [-0.5] * 4, atol=1e-9)
    # Lost poses are markers, not part of the line; body 1 has 3 ok frames.
    assert len(line_with_label(x_ax, "body 1 (right) estimate").get_ydata()) == 3
    np.testing.assert_allclose(line_with_label(x_ax, "body 1 (right) lost").get_xdata(), [2])

    # +-2 sigma of x in the camera frame: R_z(a) diag(vx, vy) R_z(a)^T -> cos^2 vx + sin^2 vy.
    band = [c for c in x_ax.collections if c.get_label() == "body 0 (left) ±2σ (pose covariance)"][0]
    xs, lower, upper = band_extent(band)
    a = 0.3 * xs
    sigma_um = np.sqrt(np.cos(a) ** 2 * var[0] + np.sin(a) ** 2 * var[1]) * 1e6
    np.testing.assert_allclose(upper - lower, 4 * sigma_um, rtol=1e-9)
    # rz: w about z and r about z, so J_r^-1(r) e_z = e_z: sigma = sqrt(var_wz) exactly.
    band = [c for c in rz_ax.collections if c.get_label() == "body 0 (left) ±2σ (pose covariance)"][0]
    _, lower, upper = band_extent(band)
    np.testing.assert_allclose(upper - lower, 4 * math.degrees(math.sqrt(var[5])), rtol=1e-9)


def test_poses_without_truth_has_one_column_and_uses_time_when_given(tmp_path):
    rows = [{"frame": f, "body": 0, "t_s": 0.05 * f, "rotation_vector": [0, 0, 0.1],
             "translation": [1e-6 * f, 0, 0.05]} for f in range(3)]
    figure = plots.make_figure("poses", [write_lines(tmp_path / "p.jsonl", rows)])
    check_labels(figure)
    axes = labelled_axes(figure)
    assert len(axes) == 6
    assert axes[-1].get_xlabel() == "time (s)"
    line = line_with_label(axes[0], "body 0 estimate")
    np.testing.assert_allclose(line.get_xdata(), [0, 0.05, 0.1])
    np.testing.assert_allclose(line_with_label(axes[5], "body 0 estimate").get_ydata(), [math.degrees(0.1)] * 3)


def test_poses_of_live_use_the_truth_on_each_line(tmp_path):
    rows = [{"frame": f, "body": 0, "t_s": 0.2 * f, "rotation_vector": [0, 0, 0], "translation": [1e-6 * f, 0, 0.05],
             "truth": {"rotation_vector": [0, 0, 0], "translation": [1e-6 * f + 2e-7, 0, 0.05]}} for f in range(3)]
    figure = plots.make_figure("poses", [write_lines(tmp_path / "p.jsonl", rows)])
    axes = labelled_axes(figure)
    assert len(axes) == 12 and axes[-1].get_xlabel() == "time (s)"
    truth = line_with_label(axes[0], "truth (every body)")
    np.testing.assert_allclose(truth.get_xdata(), [0, 0.2, 0.4])
    np.testing.assert_allclose(truth.get_ydata(), [0.2, 1.2, 2.2], atol=1e-9)
    error_x = [ax for ax in axes if ax.get_ylabel() == "error x (um)"][0]
    np.testing.assert_allclose(line_with_label(error_x, "body 0 estimate - truth").get_ydata(), [-0.2] * 3, atol=1e-9)


def test_se2_covariance_gives_planar_sigmas(tmp_path):
    angle = 0.5
    cov = np.diag([1e-14, 4e-14, 1e-4]).tolist()
    rows = [{"frame": f, "body": 0, "rotation": rot_z(angle), "translation": [0, 0, 0.05],
             "covariance": cov} for f in range(2)]
    figure = plots.make_figure("poses", [write_lines(tmp_path / "p.jsonl", rows)])
    axes = labelled_axes(figure)
    bands = {ax.get_ylabel(): [c for c in ax.collections] for ax in axes}
    _, lo, hi = band_extent(bands["x (um)"][0])
    expect = math.sqrt(math.cos(angle) ** 2 * 1e-14 + math.sin(angle) ** 2 * 4e-14) * 1e6
    np.testing.assert_allclose(hi - lo, 4 * expect, rtol=1e-9)
    _, lo, hi = band_extent(bands["z (um)"][0])
    np.testing.assert_allclose(hi - lo, 0.0, atol=1e-12)  # SE(2): z is fixed
    _, lo, hi = band_extent(bands["rz (deg)"][0])
    np.testing.assert_allclose(hi - lo, 4 * math.degrees(1e-2), rtol=1e-9)


def test_inverse_jacobians_match_finite_differences():
    rng = np.random.default_rng(7)
    for _ in range(5):
        r = rng.normal(size=3)
        r *= 2.5 / np.linalg.norm(r) * rng.uniform(0.1, 1.0)
        R = plots.so3_exp(r)
        for right in (True, False):
            J = plots.inverse_jacobian(r, right)
            numeric = np.zeros((3, 3))
            for k in range(3):
                d = np.zeros(3)
                d[k] = 1e-6
                moved = R @ plots.so3_exp(d) if right else plots.so3_exp(d) @ R
                numeric[:, k] = (plots.so3_log(moved) - r) / 1e-6
            np.testing.assert_allclose(J, numeric, atol=1e-5)
        np.testing.assert_allclose(plots.so3_log(R), r, atol=1e-12)


# ----------------------------------------------------------------------------- live


def test_rates_marks_targets_kinds_faults_and_events(tmp_path):
    rows = []
    for i in range(6):
        row = {"frame": i, "t_s": 0.1 * i, "kind": "full" if i == 0 else "roi", "measured_hz": 10.0 + i,
               "estimated_hz": 11.0 + i, "target_hz": 0.0 if i == 0 else 30.0}
        if i == 3:
            row["event"] = "lost"
        if i == 4:
            row["fault"] = "truncated"
            row["event"] = "reacquired"
        rows.append(row)
    figure = plots.make_figure("rates", [write_lines(tmp_path / "frames.jsonl", rows)])
    check_labels(figure)
    ax = labelled_axes(figure)[0]
    assert ax.get_xlabel() == "time (s)" and ax.get_ylabel() == "frame rate (Hz)"
    texts = legend_texts(figure)
    for expected in ("target", "full scan", "scan fault", "event: lost", "event: reacquired"):
        assert expected in texts, texts
    measured = [l for l in ax.get_lines() if l.get_label().startswith("measured")][0]
    np.testing.assert_allclose(measured.get_ydata(), [10, 11, 12, 13, 14, 15])
    np.testing.assert_allclose(line_with_label(ax, "full scan").get_xdata(), [0.0])
    np.testing.assert_allclose(line_with_label(ax, "event: lost").get_xdata(), [0.3, 0.3])
    target = line_with_label(ax, "target").get_ydata()
    assert np.isnan(target[0]) and np.allclose(target[1:], 30.0)


def test_trajectory_draws_each_run_and_the_shared_truth(tmp_path):
    def run(name, offset_um, lost_frame):
        folder = tmp_path / name
        folder.mkdir()
        rows = []
        for f in range(4):
            for b in range(2):
                true_t = [1e-5 * f, -2e-4, 0.05]
                rows.append({"frame": f, "body": b, "t_s": 0.1 * f + (0.05 if name == "roi" else 0.0),
                             "status": "lost" if (f, b) == (lost_frame, 1) else "ok",
                             "rotation": rot_z(0.0),
                             "translation": [true_t[0] + offset_um * 1e-6, true_t[1], true_t[2]],
                             "truth": {"rotation": rot_z(0.0), "translation": true_t}})
        return write_lines(folder / "poses.jsonl", rows)

    figure = plots.make_figure("trajectory", [run("full", 1.0, 2), run("roi", -1.0, -1)])
    check_labels(figure)
    ax = labelled_axes(figure)[0]
    assert ax.get_xlabel().startswith("x (um") and ax.get_ylabel().startswith("y (um")
    assert ax.yaxis_inverted()
    texts = legend_texts(figure)
    assert "truth: bodies 0, 1" in texts, texts  # both arms share one model origin
    full = line_with_label(ax, "full: body 0 estimate")
    np.testing.assert_allclose(full.get_xdata(), [1, 11, 21, 31], atol=1e-9)
    np.testing.assert_allclose(full.get_ydata(), [-200] * 4, atol=1e-9)
    assert len(line_with_label(ax, "full: body 1 estimate").get_xdata()) == 3  # lost frame left out
    truth = line_with_label(ax, "truth: bodies 0, 1")
    # The truth of both runs merged by time: 8 samples along x = 0, 10, 20, 30 um.
    np.testing.assert_allclose(truth.get_xdata(), np.repeat([0, 10, 20, 30], 2), atol=1e-9)


# ----------------------------------------------------------------------------- force, report


def test_force_line_band_and_residuals(tmp_path):
    slope, offset = 0.02, -3e-10
    line = {"slope_sigma_n_per_m": 1e-4, "intercept_sigma_n": 1e-10,
            "slope_intercept_covariance": -2e-15, "t_quantile": 1.7, "error_scale": 1.5}
    e = np.linspace(0, 6e-6, 5)
    samples = [{"frame": i, "elongation_m": x, "elongation_sigma_m": 1e-8,
                "force_n": slope * x + offset + 1e-10 * (-1) ** i, "force_sigma_n": 2e-10,
                "force_elongation_covariance_n_m": -1e-18} for i, x in enumerate(e)]
    doc = {"stiffness_n_per_m": slope, "offset_n": offset, "ci90": [0.0198, 0.0202],
           "cantilever_stiffness_n_per_m": 0.03, "line": line, "samples": samples}
    path = tmp_path / "force.json"
    path.write_text(json.dumps(doc))
    figure = plots.make_figure("force", [str(path)])
    check_labels(figure)
    top, bottom = labelled_axes(figure)
    assert top.get_ylabel().endswith("(nN)") and bottom.get_xlabel() == "spring elongation e (um)"
    fit = line_with_label(top, "F = k_s e + F0 (York fit, errors in both)")
    np.testing.assert_allclose(fit.get_ydata(), (slope * fit.get_xdata() * 1e-6 + offset) * 1e9, rtol=1e-12)
    xs, lo, hi = band_extent([c for c in top.collections if c.get_label().startswith("90%")][0])
    x_m = xs * 1e-6
    half = 1.7 * np.sqrt(1.5 * (1e-20 + 2 * x_m * -2e-15 + x_m**2 * 1e-8)) * 1e9
    np.testing.assert_allclose((hi - lo) / 2, half, rtol=1e-9)
    residual = [c for c in bottom.containers][0].lines[0]
    np.testing.assert_allclose(residual.get_ydata(), [0.1 * (-1) ** i for i in range(5)], atol=1e-9)
    assert "90% confidence band of the line" in legend_texts(figure)


def test_reprojection_histogram_counts_and_rms(tmp_path):
    errors = list(np.linspace(0.0, 1.0, 201)) + [5.0]
    path = tmp_path / "reprojection_errors.json"
    path.write_text(json.dumps({"errors_px": errors, "per_observation": True, "bins": 20}))
    figure = plots.make_figure("reprojection", [str(path)])
    check_labels(figure)
    ax = labelled_axes(figure)[0]
    assert ax.get_xlabel() == "reprojection error (px)"
    heights = [p.get_height() for p in ax.patches]
    assert len(heights) == 20 and sum(heights) == len(errors)  # the outlier is in the last bin
    rms = math.sqrt(np.mean(np.square(errors)))
    rms_line = [l for l in ax.get_lines() if l.get_label().startswith("rms")][0]
    np.testing.assert_allclose(rms_line.get_xdata(), [rms, rms])
    assert f"rms {rms:.3f} px" in legend_texts(figure)


def test_matches_bars_are_the_counts(tmp_path):
    path = tmp_path / "matches.json"
    path.write_text(json.dumps({"per_frame": [50, 60, 55], "per_pair": [40, 45]}))
    figure = plots.make_figure("matches", [str(path)])
    check_labels(figure)
    top, bottom = labelled_axes(figure)
    assert [p.get_height() for p in top.patches] == [50, 60, 55]
    assert [p.get_height() for p in bottom.patches] == [40, 45]
    assert top.get_xlabel() == "frame"


# ----------------------------------------------------------------------------- the script


def run_script(*args):
    return subprocess.run([sys.executable, SCRIPT, *args], capture_output=True, text=True, timeout=120)


def test_script_writes_a_png_atomically(tmp_path, poses_files):
    poses, truth, _ = poses_files
    out = tmp_path / "out" / "poses.png"
    out.parent.mkdir()
    done = run_script("--kind", "poses", poses, "--truth", truth, "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert os.listdir(out.parent) == ["poses.png"]  # no temporary file left
    assert os.stat(out).st_mode & 0o044  # readable by others (not mkstemp's 0600)


@pytest.mark.parametrize("case, content, needle", [
    ("missing", None, "cannot open"),
    ("empty", "", "no rows"),
    ("not json", "{oops\n", ":1: not a JSON line"),
    ("no field", json.dumps({"t_s": 0.1, "estimated_hz": 3, "target_hz": 0}) + "\n", 'expected a number "measured_hz"'),
    ("not finite", json.dumps({"t_s": 0.1, "estimated_hz": 3, "target_hz": 0}).replace("}", ', "measured_hz": NaN}') + "\n",
     '"measured_hz" is not finite'),
])
def test_bad_input_is_one_line_naming_the_file_exit_2(tmp_path, case, content, needle):
    path = tmp_path / "frames.jsonl"
    if content is not None:
        path.write_text(content)
    out = tmp_path / "rates.png"
    done = run_script("--kind", "rates", str(path), "-o", str(out))
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and needle in lines[0], done.stderr
    assert not out.exists() and os.listdir(tmp_path) == (["frames.jsonl"] if content is not None else [])


def test_bad_input_of_other_kinds(tmp_path):
    poses = write_lines(tmp_path / "p.jsonl", [{"frame": 0, "body": 0, "translation": [0, 0, 1]}])
    with pytest.raises(plots.InputError, match='p.jsonl:1: expected "rotation" or "rotation_vector"'):
        plots.make_figure("poses", [poses])
    bad_cov = write_lines(tmp_path / "c.jsonl", [{"frame": 0, "body": 0, "rotation_vector": [0, 0, 0],
                                                  "translation": [0, 0, 1], "covariance": [[1, 0], [0, 1]]}])
    with pytest.raises(plots.InputError, match="c.jsonl:1: \"covariance\" is 2x2"):
        plots.make_figure("poses", [bad_cov])
    force = tmp_path / "force.json"
    force.write_text(json.dumps({"samples": [{"elongation_m": 0}], "stiffness_n_per_m": 1}))
    with pytest.raises(plots.InputError, match='force.json: expected an object "line"'):
        plots.make_figure("force", [str(force)])
    errors = tmp_path / "reprojection_errors.json"
    errors.write_text(json.dumps({"errors_px": []}))
    with pytest.raises(plots.InputError, match='"errors_px" is empty'):
        plots.make_figure("reprojection", [str(errors)])
    with pytest.raises(plots.InputError, match="takes one FRAMES.jsonl, got 2"):
        plots.make_figure("rates", [poses, poses])
    with pytest.raises(plots.InputError, match="--truth is for --kind poses"):
        plots.make_figure("rates", [poses], poses)
    ground = write_lines(tmp_path / "gt.jsonl", [{"frame": 0, "body": "a", "pose": {"rotation_vector": [0, 0, 0], "translation": [0, 0, 1]}},
                                                 {"frame": 0, "body": "b", "pose": {"rotation_vector": [0, 0, 0], "translation": [0, 0, 1]}}])
    with pytest.raises(plots.InputError, match=r"gt.jsonl: body 1 \(b\) is not in"):
        plots.make_figure("poses", [write_lines(tmp_path / "one.jsonl", [{"frame": 0, "body": 0, "rotation_vector": [0, 0, 0], "translation": [0, 0, 1]}])], ground)
