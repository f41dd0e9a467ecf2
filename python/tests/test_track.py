"""Tracking from Python against `semvis track` on one simulated sequence, and from a ScanResult."""

import numpy as np
import pytest

import semvis


def python_poses(seq):
    """Tracks seq's frames from Python as `semvis track` does: same models, camera, initial
    poses (the truth of frame 0), options, images and scan times."""
    camera = semvis.read_camera(seq["camera"])
    initial = [t["pose"] for t in seq["truth"] if t["frame"] == 0]  # pose dicts, as in the file
    tracker = semvis.Tracker(camera, [str(m) for m in seq["models"]], initial,
                             options={"scan_compensation": True})
    lines = []
    for f, path in enumerate(seq["frames"]):
        image = semvis.read_image(path)
        mid_s, row_times = semvis.read_frame_times(path, image.image.shape[0])
        result = tracker.track(image if f % 2 else image.image, time_s=mid_s, row_times_s=row_times)  # SemImage or its array
        lines += [(f, b, body) for b, body in enumerate(result.bodies)]
    return tracker, lines


def test_same_poses_as_the_cli(gripper_sequence):
    _, lines = python_poses(gripper_sequence)
    cli = gripper_sequence["cli_poses"]
    assert len(lines) == len(cli) == 8
    for (f, b, body), c in zip(lines, cli):
        assert (c["frame"], c["body"]) == (f, b)
        assert body.status == c["status"] == "ok"
        np.testing.assert_allclose(body.pose.rotation, np.array(c["rotation"]), rtol=0, atol=1e-12)
        np.testing.assert_allclose(body.pose.translation, np.array(c["translation"]), rtol=0, atol=1e-12)
        np.testing.assert_allclose(body.covariance, np.array(c["covariance"]), rtol=1e-12, atol=1e-24)
        assert (body.samples, body.used, body.iterations) == (c["samples"], c["used"], c["iterations"])
        assert body.rms_px == pytest.approx(c["rms_px"], rel=1e-12)


def image_error_px(camera, mesh, estimate, truth):
    """Mean image distance (px) between two poses of the mesh's vertices that the truth puts in
    the image (the arms run out of the field, where an out-of-plane tilt moves them most)."""
    at_truth = camera.project(mesh.vertices, truth)
    inside = (at_truth[:, 0] >= 0) & (at_truth[:, 0] < camera.width) & (at_truth[:, 1] >= 0) & (at_truth[:, 1] < camera.height)
    moved = camera.project(mesh.vertices[inside], estimate) - at_truth[inside]
    return np.linalg.norm(moved, axis=1).mean()


def test_poses_follow_the_truth(gripper_sequence):
    """From frame 2 on (scan-time compensation has the velocity of two good frames) the arms'
    vertices project within 1 px of the simulator's truth; before it the 84 um/s motion during
    the 0.15 s scan (11 px) shears the image and biases the pose by about 3 px."""
    tracker, lines = python_poses(gripper_sequence)
    camera = semvis.read_camera(gripper_sequence["camera"])
    meshes = [semvis.read_stl(m) for m in gripper_sequence["models"]]
    truth = {(t["frame"], i % 2): semvis.SE3(t["pose"]["rotation"], t["pose"]["translation"])
             for i, t in enumerate(gripper_sequence["truth"])}
    errors = [image_error_px(camera, meshes[b], body.pose, truth[(f, b)]) for f, b, body in lines]
    print("image errors px", errors)
    assert max(errors[4:]) < 1.0 and max(errors[:4]) < 4.0


def test_scan_result_and_array_give_the_same_pose():
    """track(ScanResult) uses the scan's image, mask, mid time and row times; the same through
    arrays gives the same pose to the last bit."""
    scenario = str(semvis_source() / "scenarios" / "gripper_rectangle.json")
    sem = semvis.SimulatedSem.from_scenario(scenario, speed_m_per_s=0.0)  # static: no scan shear
    request = sem.frame_request()
    t0 = sem.now_s + 0.5 * 0.1511  # the first frame's middle (500x500 at 500 ns)
    initial = [pose for _, pose in sem.ground_truth(t0)]
    meshes = sem.body_meshes
    camera = sem.camera(request)
    a = semvis.Tracker(camera, meshes, initial)
    b = semvis.Tracker(camera, meshes, initial)
    for _ in range(2):
        scan = sem.scan(request)
        ra = a.track(scan)
        rb = b.track(np.array(scan.image), time_s=scan.mid_time_s, row_times_s=scan.row_times(),
                     mask=np.array(scan.mask))
        for x, y in zip(ra.bodies, rb.bodies):
            assert x.status == y.status == "ok"
            np.testing.assert_array_equal(x.pose.matrix(), y.pose.matrix())
    truth = [p for _, p in sem.ground_truth(scan.mid_time_s)]
    errors = [image_error_px(camera, m, body.pose, t) for m, body, t in zip(meshes, ra.bodies, truth)]
    print("image errors px", errors)
    assert max(errors) < 1.0


def test_options_dict_round_trip():
    defaults = semvis.default_tracker_options()
    assert defaults["search"]["half_length_px"] == 12 and defaults["velocity_gate_sigma"] == 3.0
    assert defaults["edges"]["sharp_angle_deg"] == pytest.approx(30.0, abs=1e-12)
    assert semvis.tracker_options(defaults) == defaults
    changed = semvis.tracker_options({"se2": True, "search": {"half_length_px": 8}})
    assert changed["se2"] is True and changed["search"]["half_length_px"] == 8
    assert changed["loss"] == defaults["loss"]


def semvis_source():
    from conftest import SOURCE_DIR
    return SOURCE_DIR


def test_constraints_by_body_name():
    """Constraints given as a dict name bodies by body_names; they change the solution and still
    track the static gripper within 1 px; a wrong name is a ValueError with its JSON path."""
    scenario = str(semvis_source() / "scenarios" / "gripper_rectangle.json")
    sem = semvis.SimulatedSem.from_scenario(scenario, speed_m_per_s=0.0)
    scan = sem.scan()
    truth = [p for _, p in sem.ground_truth(scan.mid_time_s)]
    camera, meshes, names = sem.camera(), sem.body_meshes, sem.body_names
    linked = {"constraints": [{"type": "linked", "body": "gripper_left", "other": "gripper_right",
                               "free": [[1, 0, 0, 0, 0, 0]]}]}
    free = semvis.Tracker(camera, meshes, truth).track(scan)
    tied = semvis.Tracker(camera, meshes, truth, constraints=linked, body_names=names).track(scan)
    assert all(b.status == "ok" for b in tied.bodies)
    assert max(np.abs(a.pose.matrix() - b.pose.matrix()).max() for a, b in zip(free.bodies, tied.bodies)) > 1e-9
    errors = [image_error_px(camera, m, b.pose, t) for m, b, t in zip(meshes, tied.bodies, truth)]
    assert max(errors) < 1.0
    with pytest.raises(ValueError, match=r'^constraints: constraints\[0\]\.body: no body named "nobody"'):
        semvis.Tracker(camera, meshes, truth, constraints={"constraints": [{"type": "optical_axis", "body": "nobody"}]},
                       body_names=names)


def test_scenario_faults_are_scanned_and_reported():
    """A scenario's faults go through the fault injector: the scheduled scan reports its lost
    lines (complete False, fault text, mask 0 there), and tracking it skips the lost pixels."""
    import json
    scenario = json.loads((semvis_source() / "scenarios" / "gripper_rectangle.json").read_text())
    scenario["bodies"][0]["trajectory"][0]["speed_um_s"] = 0.0
    scenario["faults"] = {"schedule": [{"scan": 1, "kind": "dropped_lines"}]}
    sem = semvis.SimulatedSem(scenario)
    first = sem.scan()
    tracker = semvis.Tracker(sem.camera(), sem.body_meshes, [p for _, p in sem.ground_truth(first.mid_time_s)])
    tracker.track(first)
    faulty = sem.scan()
    assert first.complete and not faulty.complete and "dropped_lines" in faulty.fault
    lost_rows = np.flatnonzero(faulty.mask.max(axis=1) == 0)
    assert len(lost_rows) > 0 and np.isnan(faulty.row_times()[lost_rows]).all()
    assert (faulty.image[lost_rows] == 0).all()
    result = tracker.track(faulty)
    assert all(b.status in ("ok", "unscanned") for b in result.bodies)
