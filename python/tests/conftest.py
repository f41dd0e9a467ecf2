"""Shared fixtures of the pytest suite beside the bindings (run by ctest as python/<name>).

ctest sets PYTHONPATH to <build>/python, SEMVIS_CLI to the `semvis` executable and
SEMVIS_SOURCE_DIR / SEMVIS_SHARED_DIR; run by hand with the same variables.
"""

import json
import os
import pathlib
import subprocess

import pytest

SOURCE_DIR = pathlib.Path(os.environ.get("SEMVIS_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))
SHARED_DIR = pathlib.Path(os.environ.get("SEMVIS_SHARED_DIR", SOURCE_DIR.parent / "shared"))


def cli_path():
    path = os.environ.get("SEMVIS_CLI")
    if not path or not os.access(path, os.X_OK):
        pytest.skip("SEMVIS_CLI (the semvis executable) is not set; ctest sets it")
    return path


def run_cli(*args):
    """Runs `semvis ARGS`, returns stdout; fails the test with stderr on a non-zero exit."""
    done = subprocess.run([cli_path(), *map(str, args)], capture_output=True, text=True)
    assert done.returncode == 0, f"semvis {' '.join(map(str, args))}: {done.stderr}"
    return done.stdout


@pytest.fixture(scope="session")
def gripper_sequence(tmp_path_factory):
    """4 frames of the gripper on the rectangle path (500x500, 200x), the two arm models as STL
    and `semvis track`'s poses of them (with scan-time compensation), all from the CLI."""
    root = tmp_path_factory.mktemp("gripper")
    run_cli("model", "gripper", "-o", root / "gripper.stl")
    run_cli("simulate", SOURCE_DIR / "scenarios" / "gripper_rectangle.json", "-o", root / "seq",
            "--frames", 4, "--speed-um-s", 84)
    frames = sorted((root / "seq").glob("frame_*.tif"))
    models = [root / "gripper_left.stl", root / "gripper_right.stl"]
    args = ["track", "--camera", root / "seq" / "camera.json"]
    for m in models:
        args += ["--model", m]
    args += ["--ground-truth", root / "seq" / "ground_truth.jsonl", "--compensate-scan-motion",
             "-o", root / "poses.jsonl", *frames]
    run_cli(*args)
    truth = [json.loads(line) for line in (root / "seq" / "ground_truth.jsonl").read_text().splitlines() if line]
    poses = [json.loads(line) for line in (root / "poses.jsonl").read_text().splitlines() if line]
    return {"root": root, "frames": frames, "models": models, "truth": truth, "cli_poses": poses,
            "camera": root / "seq" / "camera.json"}
