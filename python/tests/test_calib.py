"""Calibration from Python: the eq. 3.7 fit, drift of a synthetic series, calib.json dicts."""

import numpy as np
import pytest

import semvis

LAMBDA, OFFSET = 8.75, 0.040  # 1/m, m


def samples(noise=0.0, seed=2):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(12):
        m, wd, w = [100, 200, 500, 1000][i % 4], [0.005, 0.010, 0.015][i % 3], 1024
        f = LAMBDA * m * (wd + OFFSET) * w
        out.append({"source": f"cal{i}", "f_px": f * (1 + noise * rng.normal()), "f_sigma_px": f * 1e-3,
                    "magnification": m, "working_distance_m": wd, "width": w})
    return out


def test_fit_optics_recovers_lambda_and_offset():
    exact = semvis.fit_optics(samples())
    assert exact["lambda_per_m"] == pytest.approx(LAMBDA, rel=1e-9)
    assert exact["offset_m"] == pytest.approx(OFFSET, rel=1e-9)
    noisy = semvis.fit_optics(samples(noise=1e-3))
    assert abs(noisy["lambda_per_m"] - LAMBDA) < 3 * noisy["lambda_sigma_per_m"]
    assert abs(noisy["offset_m"] - OFFSET) < 3 * noisy["offset_sigma_m"]
    assert noisy["inliers"] == 12 and noisy["outliers"] == 0
    bad = samples(noise=1e-3)
    bad[5]["f_px"] *= 1.05  # 50 sigma off
    flagged = semvis.fit_optics(bad)
    assert flagged["outliers"] == 1 and [c["outlier"] for c in flagged["calibrations"]].index(True) == 5
    missing = samples()
    del missing[3]["f_sigma_px"]
    with pytest.raises(ValueError, match=r"^samples\[3\]: f_sigma_px: missing$"):
        semvis.fit_optics(missing)


def texture(x, y):
    """A smooth band-limited texture, exact at any sub-pixel position."""
    rng = np.random.default_rng(5)
    image = np.zeros_like(x)
    for _ in range(40):
        k = rng.uniform(0.05, 0.35, size=2) * rng.choice([-1, 1], size=2)
        image += np.cos(k[0] * x + k[1] * y + rng.uniform(0, 2 * np.pi))
    return image


def test_measure_drift_of_a_uniform_shift():
    rate = np.array([0.6, -0.3])  # px/min
    times = np.arange(6) * 30.0   # s
    y, x = np.mgrid[0:256, 0:256].astype(float)
    frames = []
    for t in times:
        dx, dy = rate * t / 60.0
        image = texture(x - dx, y - dy)
        frames.append(np.round(20000 + 2000 * image).astype(np.uint16))
    drift = semvis.measure_drift(frames, times, pixel_size_m=50e-9)
    np.testing.assert_allclose(drift["rate_px_per_min"], rate, atol=0.01)
    np.testing.assert_allclose(drift["rate_nm_per_min"], rate * 50, atol=0.5)
    assert drift["uniform"] and drift["linear"]
    with pytest.raises(ValueError):
        semvis.measure_drift(frames, times[:3])


def calibration_dict(regime="perspective"):
    return {"regime": regime, "f_px": 90000.0, "f_sigma_px": 900.0, "principal_point_px": [249.5, 250.5],
            "image_size_px": [500, 500], "pixel_size_m": 1.1e-6, "magnification": 200.0,
            "working_distance_m": 0.010, "reprojection_rms_px": 0.3, "points": 100, "frames": [],
            "distortion": {"model": "none", "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0, "max_corner_px": 0.0}}


def test_calibration_dicts(tmp_path):
    camera = semvis.calibration_camera(calibration_dict())
    assert (camera.fu, camera.fv, camera.u0, camera.v0, camera.width) == (90000.0, 90000.0, 249.5, 250.5, 500)
    parallel = semvis.calibration_camera(calibration_dict("parallel"))
    assert parallel.k == pytest.approx(1 / 1.1e-6, rel=1e-15)
    semvis.write_calibration(tmp_path / "calib.json", calibration_dict())
    back = semvis.read_calibration(tmp_path / "calib.json")
    assert back["f_px"] == 90000.0 and back["principal_point_px"] == [249.5, 250.5]
    broken = calibration_dict()
    del broken["f_px"]
    with pytest.raises(ValueError, match=r"^calibration: f_px: missing$"):
        semvis.calibration_camera(broken)
    with pytest.raises(OSError):
        semvis.read_calibration(tmp_path / "missing.json")


def brassica():
    from conftest import SHARED_DIR
    return sorted((SHARED_DIR / "data" / "real" / "brassica").glob("*.jpg"))


def test_tilt_series_matches_the_cli(tmp_path):
    """calibrate_tilt_series on the real brassica series (tilts unknown: estimated) gives the
    calibration of `semvis calibrate` on the same files."""
    import json
    from conftest import run_cli
    files = brassica()
    if len(files) < 3:
        pytest.skip("../shared/data/real/brassica not found")
    cli = json.loads(run_cli("calibrate", *files, "-o", tmp_path / "calib.json").splitlines()[-1])
    images = [semvis.read_gray_image(str(f))[0] for f in files]  # uint16, stretched as the CLI does
    r = semvis.calibrate_tilt_series(images, names=[str(f) for f in files])
    assert r["ok"], r["reason"]
    c = r["calibration"]
    print("cli", cli["f_px"], cli["tilts_deg"], "python", c["f_px"], [f["tilt_deg"] for f in c["frames"]])
    assert c["regime"] == cli["regime"]
    # Two CLI runs agree to ~1e-13 (threaded bundle adjustment): rel 1e-9.
    assert c["f_px"] == pytest.approx(cli["f_px"], rel=1e-9)
    assert c["reprojection_rms_px"] == pytest.approx(cli["reprojection_rms_px"], rel=1e-9)
    assert c["reprojection_rms_px"] <= 0.5  # issue 14's bar on real data
    np.testing.assert_allclose([f["tilt_deg"] for f in c["frames"]], cli["tilts_deg"], atol=1e-4)
    assert c["points"] == cli["points"]
    assert r["tracks"] > 0 and len(r["corners_per_frame"]) == len(files)
    # The result is a calib.json dict: it writes and reads back.
    semvis.write_calibration(tmp_path / "py.json", c)
    assert semvis.read_calibration(tmp_path / "py.json")["f_px"] == pytest.approx(c["f_px"], rel=1e-12)


def test_tilt_series_bad_input():
    flat = np.full((64, 64), 100, dtype=np.uint8)
    with pytest.raises(ValueError, match="3"):
        semvis.calibrate_tilt_series([flat, flat])
    with pytest.raises(TypeError, match="images"):
        semvis.calibrate_tilt_series("not a list")
    with pytest.raises(TypeError, match=r"images\[1\]"):
        semvis.calibrate_tilt_series([flat, np.zeros((64, 64), dtype=np.float64), flat])
    with pytest.raises(ValueError):
        semvis.calibrate_tilt_series([flat, flat, flat])  # no texture
