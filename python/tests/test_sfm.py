"""Structure from motion from Python: the real brassica series gives the CLI's reconstruction,
and factorize() recovers an exact rank-4 affine measurement matrix."""

import json

import numpy as np
import pytest

import semvis
from conftest import SHARED_DIR, run_cli

BRASSICA = sorted((SHARED_DIR / "data" / "real" / "brassica").glob("*.jpg"))


@pytest.mark.skipif(len(BRASSICA) < 3, reason="../shared/data/real/brassica not found")
def test_brassica_matches_the_cli(tmp_path):
    cli = json.loads(run_cli("reconstruct", "--no-report", "-o", tmp_path / "cli", *BRASSICA).splitlines()[-1])
    rec = semvis.reconstruct([str(p) for p in BRASSICA])
    print("cli", cli["points"], cli["rms_px"], "python", len(rec.points), rec.rms_px)
    assert len(rec.points) == cli["points"]
    # Reproducible (issue 17): the same images and options give the same result, digit for digit.
    assert rec.rms_px == cli["rms_px"]
    assert rec.affine_rms_px == cli["affine_rms_px"]
    assert rec.units == cli["units"] == "px"
    np.testing.assert_allclose(np.degrees(rec.cameras["angle_rad"]), cli["angles_deg"], atol=1e-4)
    # The mesh too (its level set no longer depends on memory addresses): the same triangles.
    assert rec.mesh is not None and len(rec.mesh) == cli["mesh"]["triangles"]
    # The arrays agree with each other: points reproject through the cameras to the kept
    # observations with the reported RMS (of the 2D image distances).
    m, w = rec.observations
    cams = rec.cameras
    residuals = []
    for f in range(len(cams["scale"])):
        projected = cams["scale"][f] * rec.points @ cams["camera_from_world"][f][:2].T + cams["translation_px"][f]
        seen = w[2 * f] > 0
        residuals.append(np.linalg.norm(projected[seen] - m[2 * f:2 * f + 2, seen].T, axis=1))
    assert np.sqrt(np.mean(np.concatenate(residuals) ** 2)) == pytest.approx(rec.rms_px, rel=1e-9)
    assert rec.colors.shape == (len(rec.points), 3) and rec.colors.dtype == np.uint8


def test_factorize_recovers_an_exact_affine_matrix():
    rng = np.random.default_rng(3)
    frames, points = 6, 40
    x = rng.normal(size=(points, 3))
    rows = []
    for _ in range(frames):
        r = semvis.SO3.exp(rng.normal(size=3) * 0.3).matrix()
        rows.append(np.c_[1.7 * r[:2], rng.normal(size=(2, 1)) * 50])
    a = np.vstack(rows)                       # 2F x 4
    m = a @ np.c_[x, np.ones(points)].T      # 2F x P
    w = np.ones_like(m)
    result = semvis.factorize(m, w, rank=4)
    assert result.rms < 1e-9
    np.testing.assert_allclose(result.a @ result.b.T, m, atol=1e-8)
    np.testing.assert_allclose(result.b[:, 3], 1.0, atol=1e-12)
    w[0:2, :10] = 0  # missing data: camera basis constraints, then refinement
    w[6:8, 25:] = 0
    missing = semvis.factorize(m, w, rank=4)
    assert missing.rms < 1e-6
    with pytest.raises(ValueError, match="W: expected M's shape"):
        semvis.factorize(m, w[:, :5])
