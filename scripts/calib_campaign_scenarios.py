#!/usr/bin/python3
"""Writes a scenario family over (magnification, working distance) from one template (issue 14
item 5): the calibration campaign's tilt series from scenarios/specimen_tilt_100x_wd15.json, or
drift series from scenarios/drift_10000x.json. Every body length (the generator options' *_um and
the texture's grain_um) is scaled by M_template / M, so that the specimen fills the field with
the same texture in pixels at every magnification.

usage: calib_campaign_scenarios.py TEMPLATE OUT_DIR --magnifications 50,75,100,150 \
           --working-distances-mm 5,15,25 [--frames N] [--width PX] [--frame-interval-s S]
           [--dwell-ns NS]
Prints one line per scenario: the file, M, d_w (mm)."""
import argparse
import copy
import json
import os
import sys


def scaled(template, magnification, wd_mm, frames, width, interval_s, dwell_ns):
    s = copy.deepcopy(template)
    scale = template["microscope"]["magnification"] / magnification
    mic = s["microscope"]
    mic["magnification"] = magnification
    mic["working_distance_mm"] = wd_mm
    if width:
        mic["width"] = mic["height"] = width
    if dwell_ns:
        mic["dwell_ns"] = dwell_ns
    if frames:
        s["sequence"]["frames"] = frames
    if interval_s:
        s["sequence"]["frame_interval_s"] = interval_s
    # A tilt step must fall between two scans: a step period shorter than 1.5 scan times + 1 s
    # (the 2 s of the template at 1000 x 1000 px and 2 us is one scan) becomes that, and so does
    # the frame interval.
    pixels = mic.get("width", 512) * mic.get("height", 512)
    scan_s = 1.5 * pixels * mic.get("dwell_ns", 500.0) * 1e-9 + 1.0
    for body in s["bodies"]:
        for motion in body.get("trajectory", []):
            if "step_period_s" in motion and motion["step_period_s"] < scan_s:
                motion["step_period_s"] = scan_s
                s["sequence"]["frame_interval_s"] = scan_s
    for body in s["bodies"]:
        options = body.get("options", {})
        for key in list(options):
            if key.endswith("_um"):
                options[key] = options[key] * scale
        if "grain_um" in body.get("texture", {}):
            body["texture"]["grain_um"] *= scale
    s["description"] = (f"{template.get('description', '')} -- made at {magnification:g}x, WD {wd_mm:g} mm, "
                        f"its lengths scaled by {scale:g} (calib_campaign_scenarios.py)")
    return s


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("template")
    p.add_argument("out_dir")
    p.add_argument("--magnifications", default="50,75,100,150")
    p.add_argument("--working-distances-mm", default="5,15,25")
    p.add_argument("--frames", type=int, default=0)
    p.add_argument("--width", type=int, default=0)
    p.add_argument("--frame-interval-s", type=float, default=0)
    p.add_argument("--dwell-ns", type=float, default=0)
    a = p.parse_args()
    try:
        template = json.load(open(a.template))
        ms = [float(x) for x in a.magnifications.split(",")]
        wds = [float(x) for x in a.working_distances_mm.split(",")]
    except (OSError, ValueError) as e:
        print(f"calib_campaign_scenarios: {e}", file=sys.stderr)
        return 2
    if any(m <= 0 for m in ms) or any(w <= 0 for w in wds):
        print("calib_campaign_scenarios: magnifications and working distances must be > 0", file=sys.stderr)
        return 2
    os.makedirs(a.out_dir, exist_ok=True)
    for m in ms:
        for wd in wds:
            stem = os.path.splitext(os.path.basename(a.template))[0]
            name = os.path.join(a.out_dir, f"{stem}_{m:g}x_wd{wd:g}.json")
            tmp = name + ".tmp"
            with open(tmp, "w") as f:
                json.dump(scaled(template, m, wd, a.frames, a.width, a.frame_interval_s, a.dwell_ns), f, indent=1)
            os.replace(tmp, name)
            print(f"{name} {m:g} {wd:g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
