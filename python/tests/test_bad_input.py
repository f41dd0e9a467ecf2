"""Bad input from Python: one-line errors of the right type that name the argument or the JSON
path, and never a crash when every public function gets wrong types."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import semvis
from conftest import SOURCE_DIR

CAMERA = semvis.ParallelCamera(k=1e6, u0=255.5, v0=255.5, width=512, height=512)


def sphere_tracker():
    mesh = semvis.make_sphere(diameter_m=100e-6, frequency=2)
    return semvis.Tracker(CAMERA, [mesh], [semvis.SE3(np.eye(3), [0, 0, 0.05])])


@pytest.mark.parametrize("image, error, text", [
    (np.zeros((512, 512)), TypeError, "image: expected a (height, width) array of dtype uint16, got dtype float64"),
    (np.zeros((512, 512), np.int32), TypeError, "image: expected a (height, width) array of dtype uint16, got dtype int32"),
    ([[1, 2], [3, 4]], TypeError, "image: expected a (height, width) numpy array of uint16, got list"),
    (np.zeros((512, 512, 1), np.uint16), ValueError, "image: expected a (height, width) array, got shape (512, 512, 1)"),
    (np.zeros((512, 1024), np.uint16)[:, ::2], ValueError, "image: expected rows of contiguous pixels"),
    (np.zeros((512, 512), np.uint16).T[::-1], ValueError, "image: expected rows of contiguous pixels"),
    (np.zeros((100, 100), np.uint16), ValueError, "image is 100x100 but the camera is 512x512"),
])
def test_track_rejects_bad_images(image, error, text):
    with pytest.raises(error) as e:
        sphere_tracker().track(image)
    assert text in str(e.value) and "\n" not in str(e.value)


def test_bad_arrays_name_the_argument_and_shape():
    with pytest.raises(ValueError, match=r"^points: expected an \(N, 3\) array, got shape \(4,\)$"):
        CAMERA.project(np.zeros(4))
    with pytest.raises(ValueError, match=r"^pixels: expected an \(N, 2\) array, got shape \(3, 3\)$"):
        CAMERA.unproject(np.zeros((3, 3)))
    with pytest.raises(TypeError, match=r"^points: expected an array of real numbers, got dtype complex128$"):
        CAMERA.project(np.zeros((2, 3), complex))
    with pytest.raises(ValueError, match=r"^xi: expected shape \(6,\), got \(2, 3\)$"):
        semvis.SE3.exp(np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"^translation: expected finite numbers, got NaN or infinity$"):
        semvis.SE3(np.eye(3), [0, np.nan, 0])
    with pytest.raises(ValueError, match=r"^row_times_s: expected an \(height,\) array with height = 512"):
        sphere_tracker().track(np.zeros((512, 512), np.uint16), row_times_s=np.zeros(3))
    with pytest.raises(TypeError, match=r"^mask: expected a \(height, width\) array of dtype uint8, got dtype uint16$"):
        sphere_tracker().track(np.zeros((512, 512), np.uint16), mask=np.ones((512, 512), np.uint16))


def test_nan_poses_and_bad_keys_name_the_json_path():
    mesh = semvis.make_sphere(diameter_m=100e-6, frequency=2)
    nan_pose = {"rotation_vector": [0, 0, 0], "translation": [0, float("nan"), 0.05]}
    with pytest.raises(ValueError, match=r"^initial_poses\[0\]: translation\[1\]: expected a finite number, got nan$"):
        semvis.Tracker(CAMERA, [mesh], [nan_pose])
    with pytest.raises(ValueError, match=r"^initial_poses\[0\]: translation: missing$"):
        semvis.Tracker(CAMERA, [mesh], [{"rotation_vector": [0, 0, 0], "translaton": [0, 0, 0.05]}])
    with pytest.raises(ValueError, match=r"^options: search\.half_lenght_px: unknown option$"):
        semvis.Tracker(CAMERA, [mesh], [semvis.SE3()], options={"search": {"half_lenght_px": 3}})
    scenario = {"microscope": {"magnification": 200}, "bodies": [{"name": "s", "generator": "sphere", "nme": 1}]}
    with pytest.raises(ValueError, match=r"^scenario: bodies\[0\]\.nme: unknown key$"):
        semvis.SimulatedSem(scenario)
    scenario["bodies"][0] = {"name": "s", "generator": "sphere", "pose": {"translation_um": [0, float("nan"), 0]}}
    with pytest.raises(ValueError, match=r"^scenario: bodies\[0\]\.pose\.translation_um\[1\]: expected a finite number"):
        semvis.SimulatedSem(scenario)
    with pytest.raises(ValueError, match=r"^options: features\.max_sfit: unknown key$"):
        semvis.reconstruct([], {"features": {"max_sfit": 10}})


def test_library_errors_keep_their_one_line_message(tmp_path):
    with pytest.raises(OSError) as e:
        semvis.read_image(tmp_path / "missing.tif")
    assert str(e.value) == f"{tmp_path / 'missing.tif'}: no such file"
    (tmp_path / "cam.json").write_text('{"model": "perspective", "fu": -1}')
    with pytest.raises(ValueError) as e:
        semvis.read_camera(tmp_path / "cam.json")
    assert str(e.value).startswith(f"{tmp_path / 'cam.json'}: ") and "semvis/" not in str(e.value)
    with pytest.raises(ValueError, match="need at least 3 images|at least 3"):
        semvis.reconstruct([np.zeros((64, 64), np.uint8)] * 2)


# Every public callable and method, called with wrong types, in a child process so that a crash
# shows as its exit status instead of killing the test run.
FUZZ = textwrap.dedent("""
    import inspect, os, sys
    import numpy as np
    import semvis

    os.chdir(sys.argv[1])
    scenario = os.path.join(sys.argv[2], "scenarios", "gripper_rectangle.json")
    sem = semvis.SimulatedSem.from_scenario(scenario, speed_m_per_s=0.0)
    scan = sem.scan()
    tracker = semvis.Tracker(sem.camera(), sem.body_meshes, [p for _, p in sem.ground_truth(scan.mid_time_s)])
    result = tracker.track(scan)
    semvis.write_sem_tiff("x.tif", np.zeros((8, 8), np.uint16))
    instances = [semvis.SE3(), semvis.SO3(), semvis.SE2(), sem.camera(), semvis.SemOptics(),
                 semvis.ParallelCamera(k=1e6, u0=1, v0=1, width=4, height=4),
                 semvis.make_sphere(frequency=1), semvis.ScanRequest(), semvis.ScanRegion(0, 0, 1, 1, 1e-6),
                 sem, scan, tracker, result, result.bodies[0], semvis.read_image("x.tif"),
                 semvis.factorize(np.ones((6, 5)), np.ones((6, 5))),
                 semvis.LiveSession(sem)]
    bad = [None, "bad", -1.5, 10**30, [], {"bad": 1}, np.zeros((2, 2)), np.zeros(3, complex), object()]
    expected = (TypeError, ValueError, OSError, RuntimeError, IndexError)
    calls = 0

    def fuzz(name, fn):
        global calls
        for arity in range(1, 4):
            for value in bad:
                calls += 1
                try:
                    fn(*([value] * arity))
                except expected:
                    pass

    skip = {"reconstruct"}  # wrong types fail before any work; see test_bad_input.py for it
    for name in semvis.__all__:
        obj = getattr(semvis, name)
        if callable(obj) and name not in skip:
            fuzz(name, obj)
    for inst in instances:
        for name in dir(inst):
            if name.startswith("_") and name not in ("__mul__", "__getitem__"):
                continue
            attr = getattr(inst, name)
            if callable(attr):
                fuzz(type(inst).__name__ + "." + name, attr)
    for value in bad:
        try:
            semvis.reconstruct(value)
        except expected:
            pass
    print("calls", calls)
""")


def test_wrong_types_everywhere_never_crash(tmp_path):
    env = dict(os.environ)
    done = subprocess.run([sys.executable, "-c", FUZZ, str(tmp_path), str(SOURCE_DIR)], capture_output=True,
                          text=True, env=env, timeout=240)
    assert done.returncode == 0, done.stderr[-3000:]
    calls = int(done.stdout.split()[-1])
    print("calls", calls)
    assert calls > 1000
