"""Reconstruct a real SEM series (default: the brassica pollen in ../shared/data/real) with
semvis.reconstruct and plot its point cloud from two sides."""
import argparse
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import semvis  # noqa: E402

REPO = pathlib.Path(__file__).resolve().parents[2]
parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("series", nargs="?", default=str(REPO.parent / "shared" / "data" / "real" / "brassica"),
                    help="folder of the series' images, in name order")
parser.add_argument("-o", "--output", default=".", help="folder for reconstruct_series.png")
args = parser.parse_args()

files = sorted(p for p in pathlib.Path(args.series).iterdir()
               if p.suffix.lower() in (".jpg", ".jpeg", ".png", ".tif", ".tiff"))
if len(files) < 3:
    parser.error(f"{args.series}: need at least 3 images, found {len(files)}")
rec = semvis.reconstruct([str(f) for f in files])  # the pipeline of `semvis reconstruct`
points, grey = rec.points, rec.colors[:, 0] / 255.0
unit = "µm" if rec.units == "m" else "px"
scale = 1e6 if rec.units == "m" else 1.0
p = (points - np.median(points, axis=0)) * scale

fig = plt.figure(figsize=(12, 4.8))
fig.subplots_adjust(wspace=0.4)
ax = fig.add_subplot(1, 2, 1, projection="3d")
ax.scatter(p[:, 0], p[:, 1], p[:, 2], c=grey, cmap="gray", s=1, depthshade=False)
ax.set(xlabel=f"x ({unit})", ylabel=f"y ({unit})", zlabel=f"z ({unit})", title="point cloud (grey: image brightness)")
ax.view_init(elev=25, azim=-60)
ax.invert_zaxis()  # z runs along the beam, away from the detector: the near side up
side = fig.add_subplot(1, 2, 2)
sc = side.scatter(p[:, 0], p[:, 2], c=rec.point_errors_px, cmap="viridis", s=1, vmin=0,
                  vmax=np.percentile(rec.point_errors_px, 99))
side.set(xlabel=f"x ({unit})", ylabel=f"z along the beam ({unit})", title="side view (beam from the top)", aspect="equal")
side.invert_yaxis()
fig.colorbar(sc, ax=side, label="reprojection RMS of the point (px)")
angles = ", ".join(f"{a:.1f}" for a in np.degrees(rec.cameras["angle_rad"]))
fig.suptitle(f"{pathlib.Path(args.series).name}: {len(files)} images, {len(points)} points, "
             f"RMS {rec.rms_px:.3f} px, rotations {angles} deg")
out = pathlib.Path(args.output) / "reconstruct_series.png"
fig.savefig(out, dpi=110, bbox_inches="tight")
print(f"{out}: {len(points)} points, reprojection RMS {rec.rms_px:.3f} px")
