#!/usr/bin/env bash
# The calibration campaign of issue 14 item 5 against the simulator's truth: tilt series of the
# rough calibration specimen at 4 magnifications x 3 working distances (made from --template,
# default scenarios/calib_textured_100x_wd15.json, the specimen with its texture fixed to the
# surface, by scripts/calib_campaign_scenarios.py) -> semvis simulate
# -> semvis calibrate each -> semvis optics-fit -> lambda and d_o against the simulator's
# (SemOptics' defaults unless the template sets microscope.optics). Acceptance: each within 1%,
# each 95% interval holding the truth. Exit 0 when met, 1 when not or when a step fails, 2 for
# bad usage.
#
# usage: scripts/calib_campaign.sh [--semvis PATH] [--out DIR] [--magnifications 50,75,100,150]
#          [--working-distances-mm 5,15,25] [--frames N] [--width PX] [--dwell-ns NS]
#          [--template SCENARIO] [--synthetic | --fit-only]
#   --dwell-ns: pixel dwell of the series (default 100 us, the slow scan of semvis_calib_eval)
#   --synthetic: no simulation or calibration; 12 calib.json from eq. 3.7 with 0.2% noise
#   (scripts/calib_synthetic.py) go straight to optics-fit (checks the fit and this script).
#   --fit-only: refit and compare the calib.json files already in DIR/calib.
set -uo pipefail
here=$(cd "$(dirname "$0")" && pwd)
src=$(dirname "$here")
semvis="$src/build/src/semvis/apps/semvis"
out=calib-campaign-out
magnifications=50,75,100,150
wds=5,15,25
frames=0
width=0
dwell_ns=100000
synthetic=0
fit_only=0
template="$src/scenarios/calib_textured_100x_wd15.json"
py=/usr/bin/python3
while [[ $# -gt 0 ]]; do
  case $1 in
    --semvis) semvis=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --magnifications) magnifications=$2; shift 2 ;;
    --working-distances-mm) wds=$2; shift 2 ;;
    --frames) frames=$2; shift 2 ;;
    --width) width=$2; shift 2 ;;
    --dwell-ns) dwell_ns=$2; shift 2 ;;
    --synthetic) synthetic=1; shift ;;
    --fit-only) fit_only=1; shift ;;
    --template) template=$2; shift 2 ;;
    *) echo "calib_campaign.sh: unknown argument '$1' (see the header of $0)" >&2; exit 2 ;;
  esac
done
[[ -x $semvis ]] || { echo "calib_campaign.sh: $semvis is not an executable (give --semvis)" >&2; exit 2; }
mkdir -p "$out/calib" || exit 1
[[ $fit_only -eq 1 ]] || rm -f "$out"/calib/*.json "$out/optics.json"

if [[ $fit_only -eq 1 ]]; then
  :
elif [[ $synthetic -eq 1 ]]; then
  "$py" "$here/calib_synthetic.py" "$out/calib" --magnifications "$magnifications" \
    --working-distances-mm "$wds" --relative-sigma 0.002 > /dev/null || exit 1
else
  "$semvis" calibrate --help > /dev/null 2>&1 ||
    { echo "calib_campaign.sh: '$semvis calibrate' is not available in this build" >&2; exit 1; }
  "$py" "$here/calib_campaign_scenarios.py" "$template" "$out/scenarios" --magnifications "$magnifications" \
    --working-distances-mm "$wds" --frames "$frames" --width "$width" --dwell-ns "$dwell_ns" \
    > "$out/scenarios.txt" || exit 1
  while read -r scenario m wd; do
    name=$(basename "$scenario" .json)
    echo "== $name: simulate, calibrate (M $m, WD $wd mm)"
    "$semvis" simulate "$scenario" -o "$out/series/$name" > "$out/series_$name.json" || exit 1
    # The specimen's tilts, from the scenario's rotation trajectory (angle0 + k step).
    tilts=$("$py" -c "
import json, sys
s = json.load(open(sys.argv[1])); r = s['bodies'][0]['trajectory'][0]
print(','.join(str(r['angle0_deg'] + k * r['step_deg']) for k in range(s['sequence']['frames'])))" "$scenario")
    "$semvis" calibrate "$out/series/$name"/frame_*.tif --tilts "$tilts" -o "$out/calib/$name.json" \
      > "$out/calibrate_$name.json" || exit 1
    cat "$out/calibrate_$name.json"
  done < "$out/scenarios.txt"
fi

"$semvis" optics-fit "$out"/calib/*.json -o "$out/optics.json" || exit 1
"$py" - "$out/optics.json" "$template" <<'EOF'
import json, sys
fit = json.load(open(sys.argv[1]))
optics = json.load(open(sys.argv[2]))["microscope"].get("optics", {})
lam = optics.get("lambda_per_m", 1 / 0.1143)
d_o = optics.get("offset_mm", 40.0) / 1e3
print("| calibration | M | d_w (mm) | f (px) | sigma f (px) | true f (px) | f error | fitted f (px) | normalised residual | outlier |")
print("|---|---|---|---|---|---|---|---|---|---|")
rows = sorted(fit["calibrations"], key=lambda c: (c["magnification"], c["working_distance_m"]))
for c in rows:
    true_f = lam * c["magnification"] * (c["working_distance_m"] + d_o) * c["width"]
    print(f"| {c['file'].split('/')[-1]} | {c['magnification']:g} | {c['working_distance_m'] * 1e3:g} | "
          f"{c['f_px']:.0f} | {c['f_sigma_px']:.0f} ({100 * c['f_sigma_px'] / c['f_px']:.1f}%) | {true_f:.0f} | "
          f"{100 * (c['f_px'] / true_f - 1):+.1f}% | {c['f_model_px']:.0f} | {c['normalised_residual']:+.2f} | "
          f"{'yes' if c['outlier'] else 'no'} |")
ok = True
for name, est, ci, truth, unit, scale in [("lambda", fit["lambda_per_m"], fit["lambda_ci_per_m"], lam, "1/m", 1),
                                          ("d_o", fit["offset_m"], fit["offset_ci_m"], d_o, "mm", 1e3)]:
    rel = est / truth - 1
    inside = ci[0] <= truth <= ci[1]
    good = abs(rel) <= 0.01 and inside
    ok = ok and good
    print(f"{name}: {est * scale:.5g} {unit} (truth {truth * scale:.5g}), {100 * rel:+.3f}%, "
          f"{100 * fit['confidence']:g}% interval [{ci[0] * scale:.5g}, {ci[1] * scale:.5g}] "
          f"{'holds' if inside else 'misses'} the truth: {'PASS' if good else 'FAIL'}")
print(f"reduced chi2 {fit['reduced_chi2']:.3f}, outliers {fit['outliers']}, dof {fit['dof']}")
sys.exit(0 if ok else 1)
EOF
