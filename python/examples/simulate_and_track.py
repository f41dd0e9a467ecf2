"""Simulate the gripper on the rectangle path (Table 4.7), track both arms, plot the error."""
import argparse, pathlib
import matplotlib; matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import semvis

parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("-o", "--output", default=".", help="folder for simulate_and_track.png")
parser.add_argument("--frames", type=int, default=12, help="frames to simulate and track")
args = parser.parse_args()
scenario = pathlib.Path(__file__).resolve().parents[2] / "scenarios" / "gripper_rectangle.json"
sem = semvis.SimulatedSem.from_scenario(str(scenario), speed_m_per_s=84e-6)
request = sem.frame_request()
scan = sem.scan(request)
tracker = semvis.Tracker(sem.camera(request), sem.body_meshes, [p for _, p in sem.ground_truth(scan.mid_time_s)],
                         options={"scan_compensation": True}, body_names=sem.body_names)
times, errors = [], []  # per frame: (bodies, x/y) error of each arm's model origin, um
for frame in range(args.frames):
    result = tracker.track(scan)  # the image, its mask and its line times: no copy, no GIL
    truth = [p for _, p in sem.ground_truth(scan.mid_time_s)]
    times.append(scan.mid_time_s)
    errors.append([(b.pose.translation - t.translation)[:2] * 1e6 for b, t in zip(result.bodies, truth)])
    scan = sem.scan(request)
errors = np.array(errors)
fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
for b, (ax, name) in enumerate(zip(axes, sem.body_names)):
    ax.axhline(0, color="0.6", lw=0.8, label="truth")
    ax.plot(times, errors[:, b, 0], "o-", label="x error")
    ax.plot(times, errors[:, b, 1], "s-", label="y error")
    ax.set(title=name, xlabel="time (s)")
    ax.legend()
axes[0].set_ylabel("tracked - true origin (µm)")
fig.suptitle(f"semvis.Tracker on the simulated rectangle path, 84 µm/s, 200x ({args.frames} frames)")
out = pathlib.Path(args.output) / "simulate_and_track.png"
fig.savefig(out, dpi=110, bbox_inches="tight")
print(f"{out}: max |error| {np.abs(errors).max():.2f} µm over {args.frames} frames")
