#!/usr/bin/python3
"""Writes the calibration campaign's scenarios (issue 14 item 5): one tilt series of the rough
calibration specimen per (magnification, working distance), made from
scenarios/specimen_tilt_100x_wd15.json with every specimen length scaled by 100 / M, so that the
specimen fills the field with the same texture in pixels at every magnification.

usage: calib_campaign_scenarios.py TEMPLATE OUT_DIR --magnifications 50,75,100,150 \
           --working-distances-mm 5,15,25 [--frames N] [--width PX]
Prints one line per scenario: the file, M, d_w (mm)."""
import argparse
import copy
import json
import os
import sys


def scaled(template, magnification, wd_mm, frames, width):
    s = copy.deepcopy(template)
    scale = 100.0 / magnification
    mic = s["microscope"]
    mic["magnification"] = magnification
    mic["working_distance_mm"] = wd_mm
    if width:
        mic["width"] = mic["height"] = width
    if frames:
        s["sequence"]["frames"] = frames
    for body in s["bodies"]:
        options = body.get("options", {})
        for key in list(options):
            if key.endswith("_um"):
                options[key] = options[key] * scale
    s["description"] = (f"Calibration campaign: the rough specimen of specimen_tilt_100x_wd15.json at "
                        f"{magnification:g}x, WD {wd_mm:g} mm, its lengths scaled by {scale:g}")
    return s


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("template")
    p.add_argument("out_dir")
    p.add_argument("--magnifications", default="50,75,100,150")
    p.add_argument("--working-distances-mm", default="5,15,25")
    p.add_argument("--frames", type=int, default=0)
    p.add_argument("--width", type=int, default=0)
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
            name = os.path.join(a.out_dir, f"campaign_{m:g}x_wd{wd:g}.json")
            tmp = name + ".tmp"
            with open(tmp, "w") as f:
                json.dump(scaled(template, m, wd, a.frames, a.width), f, indent=1)
            os.replace(tmp, name)
            print(f"{name} {m:g} {wd:g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
