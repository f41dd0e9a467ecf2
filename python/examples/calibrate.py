"""Calibrate the SEM from a tilt series without a target (thesis sec. 3.4) with
semvis.calibrate_tilt_series (default: the real brassica series in ../shared/data/real, tilts
unknown and estimated) and plot the tilts and the residual map (Fig. 3.12)."""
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
                    help="folder of the tilt series' images, in tilt order")
parser.add_argument("--tilts", help="comma-separated stage tilts (deg); default: estimated")
parser.add_argument("-o", "--output", default=".", help="folder for calibrate.png and calib.json")
args = parser.parse_args()

files = sorted(p for p in pathlib.Path(args.series).iterdir()
               if p.suffix.lower() in (".jpg", ".jpeg", ".png", ".tif", ".tiff"))
if len(files) < 3:
    parser.error(f"{args.series}: need at least 3 images, found {len(files)}")
tilts = [float(t) for t in args.tilts.split(",")] if args.tilts else None
images = [semvis.read_gray_image(str(f))[0] for f in files]
result = semvis.calibrate_tilt_series(images, tilts_deg=tilts, names=[f.name for f in files])
if not result["ok"]:
    raise SystemExit(f"{args.series}: calibration failed: {result['reason']}")
cal = result["calibration"]
out = pathlib.Path(args.output)
semvis.write_calibration(out / "calib.json", cal)

fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.8))
tilt = [f["tilt_deg"] for f in cal["frames"]]
sigma = [f.get("tilt_sigma_deg") or 0.0 for f in cal["frames"]]
left.errorbar(range(len(tilt)), tilt, yerr=sigma, marker="o", capsize=3, label=f"{cal['tilt_source']} tilt (±1σ)")
left.set(xlabel="frame", ylabel="tilt relative to the first frame (deg)", title="tilt of each frame")
left.legend()
grid = cal["residual_grid"]
shape = (grid["rows"], grid["cols"])  # the cells' mean residual (px), row-major
size = np.hypot(np.reshape(grid["mean_u_px"], shape), np.reshape(grid["mean_v_px"], shape))
size[np.reshape(grid["count"], shape) == 0] = np.nan  # cells without observations
im = right.imshow(size, cmap="viridis", extent=(0, cal["image_size_px"][0], cal["image_size_px"][1], 0))
fig.colorbar(im, ax=right, label="mean reprojection residual of the cell (px)")
right.set(xlabel="u (px)", ylabel="v (px)", title="residual map (distortion, Fig. 3.12)")
fig.suptitle(f"{pathlib.Path(args.series).name}: {cal['regime']}, f = {cal['f_px']:.0f} ± {cal['f_sigma_px']:.0f} px, "
             f"reprojection RMS {cal['reprojection_rms_px']:.3f} px, {cal['points']} points")
fig.savefig(out / "calibrate.png", dpi=110, bbox_inches="tight")
print(f"{out / 'calibrate.png'}: {cal['regime']}, f {cal['f_px']:.1f} ± {cal['f_sigma_px']:.1f} px, "
      f"rms {cal['reprojection_rms_px']:.3f} px, tilts {', '.join(f'{t:.2f}' for t in tilt)} deg")
