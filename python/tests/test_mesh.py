"""Meshes from Python: generators, STL round trips, edge classes and model-from-mask."""

import numpy as np
import pytest

import semvis


def test_prism_edges_volume_and_stl_round_trip(tmp_path):
    square = [[0, 0], [40e-6, 0], [40e-6, 20e-6], [0, 20e-6]]
    box = semvis.make_prism(square, 10e-6)
    assert box.is_watertight()
    assert box.signed_volume() == pytest.approx(40e-6 * 20e-6 * 10e-6, rel=1e-12)
    assert box.surface_area() == pytest.approx(2 * (800e-12 + 400e-12 + 200e-12), rel=1e-12)
    counts = box.edge_class_counts()
    assert counts["sharp"] == 12 and counts["boundary"] == 0  # the box's 12 edges; the rest are face diagonals
    assert counts["invisible"] == len(box) * 3 // 2 - 12
    lo, hi = box.bounding_box()
    np.testing.assert_allclose(hi - lo, [40e-6, 20e-6, 10e-6], atol=1e-18)
    semvis.write_stl(tmp_path / "box.stl", box, binary=False)
    back = semvis.read_stl(tmp_path / "box.stl")
    # ASCII keeps 17 digits: the same triangles, exactly, in the welded order of the reader.
    def corners(mesh):
        return sorted(tuple(map(tuple, mesh.vertices[t])) for t in mesh.triangles)
    assert corners(back) == corners(box)
    assert back.signed_volume() == box.signed_volume()


def test_generators_and_mesh_arrays():
    sphere = semvis.make_sphere(diameter_m=30e-6, frequency=4)
    assert len(sphere) == 20 * 16 and sphere.is_watertight()
    np.testing.assert_allclose(np.linalg.norm(sphere.vertices, axis=1), 15e-6, rtol=1e-12)
    left, right = semvis.make_gripper(gap_m=60e-6)
    assert left.bounding_box()[1][0] == pytest.approx(-30e-6, abs=1e-12)   # left jaw face at -gap/2
    assert right.bounding_box()[0][0] == pytest.approx(30e-6, abs=1e-12)
    copy = semvis.TriangleMesh(sphere.vertices, sphere.triangles)
    assert copy.signed_volume() == pytest.approx(sphere.signed_volume(), rel=1e-15)
    moved = sphere.transformed(semvis.SE3(np.eye(3), [1e-3, 0, 0]))
    np.testing.assert_allclose(moved.vertices - sphere.vertices, [[1e-3, 0, 0]] * len(sphere.vertices), atol=1e-18)
    with pytest.raises(ValueError, match=r"make_sphere: unknown option 'diameter' \(known: diameter_m, frequency\)"):
        semvis.make_sphere(diameter=1e-5)
    with pytest.raises(ValueError, match=r"triangles\[0\]: expected vertex indices in \[0, 3\)"):
        semvis.TriangleMesh(np.zeros((3, 3)), [[0, 1, 3]])


def test_model_from_mask_traces_pixel_edges():
    mask = np.zeros((60, 80), np.uint8)
    mask[10:30, 20:60] = 1  # 40 x 20 px
    model = semvis.model_from_mask(mask, pixel_size_m=1e-6, thickness_m=5e-6)
    assert model["area_px"] == pytest.approx(800.0, abs=1e-9)
    lo, hi = model["mesh"].bounding_box()
    np.testing.assert_allclose(hi - lo, [40e-6, 20e-6, 5e-6], atol=1e-15)
    assert model["mesh"].is_watertight() and model["components"] == 1
