#!/usr/bin/env python3
"""Cost of the Python module around the tracker (issue 15's overhead bar, a benchmark, not a test).

1. Tracking one 512 x 512 frame from Python against the same from C++: the same tracker (models,
   camera, initial poses, default options), the same frame, tracked N times in a row, timed
   around the calls only. C++ is `semvis track` on N copies of the frame's file name (its
   summary's "Speed" times Tracker::Track alone, excluding file reading); Python is
   Tracker.track on the frame's array. Repeated R times interleaved; the fastest run of each
   side is compared (the machine is shared; the minimum is the least disturbed).
   C++ is bench_python_overhead (python/bench/track_frame.cc): the same loop over the frame in
   memory; `semvis track` on N copies of the frame's file is timed as well (its summary's
   "Speed" times Tracker::Track alone, but it reads a file between the calls).
2. A Python loop over 1000 frames (a scan of a 128 x 128 region and the tracking of the full
   frame per iteration, every result read and every image viewed) and its resident memory.

Usage: PYTHONPATH=build/python /usr/bin/python3 bench/python_overhead.py [--build build]
"""
import argparse
import json
import pathlib
import re
import subprocess
import tempfile
import time

import numpy as np

import semvis

REPO = pathlib.Path(__file__).resolve().parents[1]


def rss_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


def scenario_512():
    scenario = json.loads((REPO / "scenarios" / "gripper_rectangle.json").read_text())
    scenario["microscope"].update(width=512, height=512)
    scenario["sequence"] = {"frames": 1}
    scenario["bodies"][0]["trajectory"][0]["speed_um_s"] = 0.0
    return scenario


def write_inputs(folder):
    """The frame, the arm models, camera and initial poses as files both sides read."""
    sem = semvis.SimulatedSem(scenario_512())
    scan = sem.scan()
    semvis.write_sem_tiff(folder / "frame.tif", scan.image)
    semvis.write_camera(folder / "camera.json", sem.camera())
    models, inits = [], []
    for name, mesh, (_, pose) in zip(sem.body_names, sem.body_meshes, sem.ground_truth(scan.mid_time_s)):
        semvis.write_stl(folder / f"{name}.stl", mesh)
        (folder / f"{name}_init.json").write_text(semvis.pose_to_json(pose))
        models.append(folder / f"{name}.stl")
        inits.append(folder / f"{name}_init.json")
    return sem, models, inits


def cpp_ms(cli, folder, models, inits, n):
    args = [cli, "track", "--camera", folder / "camera.json", "--summary", folder / "summary.txt",
            "-o", folder / "poses.jsonl"]
    for m, i in zip(models, inits):
        args += ["--model", m, "--init", i]
    done = subprocess.run([str(a) for a in args] + ["--"] + [str(folder / "frame.tif")] * n, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"semvis track failed: {done.stderr.strip()}")
    speed = re.search(r"Speed: ([0-9.]+) ms per frame", (folder / "summary.txt").read_text())
    return float(speed.group(1))


def cpp_loop_ms(bench, folder, models, inits, n):
    args = [bench, folder / "camera.json", folder / "frame.tif", n]
    for m, i in zip(models, inits):
        args += [m, i]
    done = subprocess.run([str(a) for a in args], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"bench_python_overhead failed: {done.stderr.strip()}")
    out = json.loads(done.stdout)
    return out["ms_per_track"], out["translations"]


def python_ms(folder, models, inits, n):
    camera = semvis.read_camera(folder / "camera.json")
    tracker = semvis.Tracker(camera, [semvis.read_stl(m) for m in models],
                             [semvis.read_pose(i) for i in inits])
    image = semvis.read_image(folder / "frame.tif").image
    elapsed = 0.0
    for _ in range(n):
        start = time.perf_counter()
        result = tracker.track(image)
        elapsed += time.perf_counter() - start
    assert result.all_ok()
    return elapsed / n * 1e3, [b.pose for b in result.bodies]


def memory_loop(sem, frames):
    tracker = semvis.Tracker(sem.camera(), sem.body_meshes, [p for _, p in sem.ground_truth(sem.now_s)])
    image = np.array(sem.scan().image)
    region = semvis.ScanRequest.full_frame(512, 512, 500e-9)
    region.regions = [semvis.ScanRegion(192, 192, 128, 128, 500e-9)]
    samples = []
    for i in range(frames):
        scan = sem.scan(region)
        view = scan.image
        assert view.base is scan
        result = tracker.track(image)
        _ = [(b.pose.matrix(), b.covariance, b.status) for b in result.bodies]
        if i + 1 in (100, 250, 500, 750, 1000) or i + 1 == frames:
            samples.append((i + 1, rss_mb()))
    return samples


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", default=str(REPO / "build"), help="the build folder")
    parser.add_argument("--frames", type=int, default=100, help="tracks per timed run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--loop", type=int, default=1000, help="frames of the memory loop")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = pathlib.Path(tmp)
        sem, models, inits = write_inputs(folder)
        build = pathlib.Path(args.build)
        cli = build / "src" / "semvis" / "apps" / "semvis"
        bench = build / "python" / "bench_python_overhead"
        for program in (cli, bench):
            if not program.exists():
                raise SystemExit(f"{program}: not built (build with -DSEMVIS_BUILD_BENCHMARKS=ON, or give --build)")
        cpp, cli_runs, py = [], [], []
        for _ in range(args.repeats):
            ms, cpp_t = cpp_loop_ms(bench, folder, models, inits, args.frames)
            cpp.append(ms)
            py_ms, poses = python_ms(folder, models, inits, args.frames)
            py.append(py_ms)
            cli_runs.append(cpp_ms(cli, folder, models, inits, args.frames))
        same = all(np.abs(p.translation - np.array(t)).max() < 1e-12 for p, t in zip(poses, cpp_t))
        runs = lambda xs: ", ".join(f"{x:.3f}" for x in xs)  # noqa: E731
        print(f"track one 512x512 frame, 2 bodies, {args.frames} tracks per run, {args.repeats} runs: "
              f"C++ loop {min(cpp):.3f} ms ({runs(cpp)}), Python {min(py):.3f} ms ({runs(py)}), "
              f"semvis track {min(cli_runs):.2f} ms ({runs(cli_runs)}); Python / C++ {min(py) / min(cpp):.3f} "
              f"(bar <= 1.05); same poses as C++ to 1e-12: {same}")
        samples = memory_loop(sem, args.loop)
        print("memory loop: RSS " + ", ".join(f"{mb:.1f} MB after {n}" for n, mb in samples) +
              f" frames; growth from {samples[0][0]} to {samples[-1][0]}: {samples[-1][1] - samples[0][1]:+.1f} MB")


if __name__ == "__main__":
    main()
