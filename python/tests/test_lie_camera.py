"""Lie groups and cameras from Python against their closed forms (eq. 3.5-3.9, 4.2-4.3)."""

import json

import numpy as np
import pytest

import semvis

RNG = np.random.default_rng(7)


def hat(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def test_so3_exp_is_rodrigues_and_log_inverts_it():
    for _ in range(20):
        w = RNG.normal(size=3)
        w *= RNG.uniform(0.01, 3.1) / np.linalg.norm(w)  # log returns angles in [0, pi]
        theta = np.linalg.norm(w)
        k = hat(w / theta)
        rodrigues = np.eye(3) + np.sin(theta) * k + (1 - np.cos(theta)) * k @ k
        r = semvis.SO3.exp(w)
        np.testing.assert_allclose(r.matrix(), rodrigues, atol=1e-14)
        np.testing.assert_allclose(r.log(), w, atol=1e-12)


def test_se3_exp_log_composition_and_action():
    for _ in range(20):
        xi_a, xi_b = RNG.normal(size=6) * 0.4, RNG.normal(size=6) * 0.4
        a, b = semvis.SE3.exp(xi_a), semvis.SE3.exp(xi_b)
        np.testing.assert_allclose(a.log(), xi_a, atol=1e-12)
        np.testing.assert_allclose((a * b).matrix(), a.matrix() @ b.matrix(), atol=1e-14)
        np.testing.assert_allclose((a * a.inverse()).matrix(), np.eye(4), atol=1e-14)
        p = RNG.normal(size=(5, 3))
        expected = (a.matrix() @ np.c_[p, np.ones(5)].T).T[:, :3]
        np.testing.assert_allclose(a * p, expected, atol=1e-14)
        np.testing.assert_allclose(a * p[0], expected[0], atol=1e-14)
        np.testing.assert_allclose(semvis.SE3.from_matrix(a.matrix()).matrix(), a.matrix(), atol=1e-15)
        # Ad(H) maps body twists to the target frame: H exp(xi) H^-1 = exp(Ad xi).
        xi = RNG.normal(size=6) * 0.1
        lhs = (a * semvis.SE3.exp(xi) * a.inverse()).matrix()
        np.testing.assert_allclose(lhs, semvis.SE3.exp(a.adjoint() @ xi).matrix(), atol=1e-12)


def test_se2():
    g = semvis.SE2(0.3, [1e-5, -2e-5])
    np.testing.assert_allclose(g.matrix()[:2, :2], [[np.cos(0.3), -np.sin(0.3)], [np.sin(0.3), np.cos(0.3)]], atol=1e-15)
    np.testing.assert_allclose(semvis.SE2.exp(g.log()).matrix(), g.matrix(), atol=1e-15)
    assert g.angle == pytest.approx(0.3, abs=1e-15)


def test_perspective_projection_is_eq_3_5():
    cam = semvis.PerspectiveCamera(fu=4480.0, fv=4470.0, u0=255.5, v0=250.25, width=512, height=500, s=1.5)
    p = np.c_[RNG.uniform(-2e-4, 2e-4, size=(50, 2)), RNG.uniform(0.045, 0.055, size=50)]
    expected = np.c_[4480.0 * p[:, 0] / p[:, 2] + 1.5 * p[:, 1] / p[:, 2] + 255.5, 4470.0 * p[:, 1] / p[:, 2] + 250.25]
    np.testing.assert_allclose(cam.project(p), expected, rtol=0, atol=1e-12)
    pose = semvis.SE3.exp([1e-5, -2e-5, 0.05, 0.01, -0.02, 0.3])
    np.testing.assert_allclose(cam.project(p * [1, 1, 0.1], pose), cam.project(pose * (p * [1, 1, 0.1])), atol=1e-12)
    behind = cam.project([[0.0, 0.0, -1.0]])
    assert np.isnan(behind).all()
    # Unprojection at the point's depth gives the point back.
    np.testing.assert_allclose(cam.unproject(cam.project(p), depth=p[:, 2]), p, rtol=0, atol=1e-15)
    origins, directions = cam.unproject(cam.project(p))
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(origins, 0.0, atol=0)


def test_parallel_projection_is_eq_3_9():
    cam = semvis.ParallelCamera(k=8.96e5, u0=255.5, v0=255.5, width=512, height=512)
    p = RNG.uniform(-2e-4, 2e-4, size=(50, 3))
    expected = np.c_[8.96e5 * p[:, 0] + 255.5, 8.96e5 * p[:, 1] + 255.5]
    np.testing.assert_allclose(cam.project(p), expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cam.unproject(expected, depth=p[:, 2]), p, rtol=0, atol=1e-15)


def test_sem_optics_is_eq_3_7_and_camera_json_round_trips(tmp_path):
    optics = semvis.SemOptics()
    f = optics.focal_length_px(1000.0, 0.010, 512)
    assert f == pytest.approx(optics.lambda_per_m * 1000.0 * (0.010 + optics.offset_m) * 512, rel=1e-15)
    cam = optics.perspective(1000.0, 0.010, 512, 512)
    assert (cam.fu, cam.u0, cam.v0) == (pytest.approx(f, rel=1e-15), 255.5, 255.5)
    semvis.write_camera(tmp_path / "cam.json", cam)
    back = semvis.read_camera(tmp_path / "cam.json")
    assert back.to_json() == cam.to_json()
    assert json.loads(cam.to_json())["model"] == "perspective"
    parallel = optics.parallel(1000.0, 0.010, 512, 512)
    assert parallel.k == pytest.approx(1.0 / optics.pixel_size_m(1000.0, 512), rel=1e-15)
    regime = optics.regime(1000.0, 0.010, 512, 512)
    assert set(regime) == {"max_error_px", "parallel_ok", "switch_magnification", "depth_range_m"}
