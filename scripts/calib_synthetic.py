#!/usr/bin/python3
"""Writes calib.json files (calib/calibration.h's schema) whose focal lengths follow eq. 3.7,
f = lambda M (d_w + d_o) w, with seeded Gaussian noise of a relative sigma: the input of
`semvis optics-fit` without running `semvis calibrate` (issue 14 item 5, the fit on synthetic
data). --outlier K multiplies calibration K's f by 1.05.

usage: calib_synthetic.py OUT_DIR [--lambda-per-m L] [--offset-mm D] [--magnifications ...]
           [--working-distances-mm ...] [--width PX] [--relative-sigma S] [--seed N] [--outlier K]"""
import argparse
import json
import os
import random
import sys


def calibration(f, sigma, m, wd_m, width):
    return {"regime": "perspective", "f_px": f, "f_sigma_px": sigma,
            "principal_point_px": [(width - 1) / 2, (width - 1) / 2], "pixel_size_m": None,
            "magnification": m, "working_distance_m": wd_m, "image_size_px": [width, width],
            "reprojection_rms_px": 0.05,
            "distortion": {"model": "none", "k1": 0, "k2": 0, "p1": 0, "p2": 0, "max_corner_px": 0},
            "tilt_source": "given", "frames": [], "points": 0,
            "tool": {"name": "calib_synthetic.py", "version": "0"}}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out_dir")
    p.add_argument("--lambda-per-m", type=float, default=1 / 0.1143)
    p.add_argument("--offset-mm", type=float, default=40.0)
    p.add_argument("--magnifications", default="50,75,100,150")
    p.add_argument("--working-distances-mm", default="5,15,25")
    p.add_argument("--width", type=int, default=1000)
    p.add_argument("--relative-sigma", type=float, default=0.002)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--outlier", type=int, default=-1)
    a = p.parse_args()
    rng = random.Random(a.seed)
    os.makedirs(a.out_dir, exist_ok=True)
    k = 0
    for m in [float(x) for x in a.magnifications.split(",")]:
        for wd_mm in [float(x) for x in a.working_distances_mm.split(",")]:
            truth = a.lambda_per_m * m * (wd_mm * 1e-3 + a.offset_mm * 1e-3) * a.width
            sigma = a.relative_sigma * truth
            f = truth + sigma * rng.gauss(0, 1)
            if k == a.outlier:
                f *= 1.05
            name = os.path.join(a.out_dir, f"calib_{m:g}x_wd{wd_mm:g}.json")
            with open(name + ".tmp", "w") as out:
                json.dump(calibration(f, sigma, m, wd_mm * 1e-3, a.width), out, indent=1)
            os.replace(name + ".tmp", name)
            print(name)
            k += 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
