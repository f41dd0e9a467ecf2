"""Images cross into numpy without a copy: a ScanResult's or SemImage's array is a view of the
C++ buffer, kept alive by the object that owns it."""

import gc

import numpy as np

import semvis
from conftest import SOURCE_DIR


def small_sem():
    return semvis.SimulatedSem.from_scenario(str(SOURCE_DIR / "scenarios" / "gripper_rectangle.json"),
                                             speed_m_per_s=0.0)


def test_scan_image_is_a_view_of_the_cpp_buffer():
    sem = small_sem()
    scan = sem.scan(semvis.ScanRequest.full_frame(500, 500, 500e-9))
    image = scan.image
    assert image.dtype == np.uint16 and image.shape == (500, 500)
    assert image.ctypes.data == scan.image_buffer_address  # the C++ buffer itself
    assert image.base is scan                                # owned by the result, not a copy
    again = scan.image
    assert np.shares_memory(image, again)
    image[10, 20] = 12345
    assert again[10, 20] == 12345
    assert scan.mask.base is scan and scan.mask.min() == 1


def test_view_keeps_its_owner_alive():
    scan = small_sem().scan()
    image = scan.image
    expected = image.copy()
    del scan
    gc.collect()
    np.testing.assert_array_equal(image, expected)  # the buffer lives as long as the view


def test_read_image_is_a_view(tmp_path):
    data = (np.arange(64 * 48, dtype=np.uint16) * 7).reshape(48, 64)
    semvis.write_sem_tiff(tmp_path / "x.tif", data, {"magnification": 200.0, "working_distance_m": 0.01})
    sem_image = semvis.read_image(tmp_path / "x.tif")
    image = sem_image.image
    assert image.base is sem_image
    np.testing.assert_array_equal(image, data)
    assert sem_image.metadata["magnification"] == 200.0
    assert sem_image.metadata["pixel_size_m"] is None  # unknown -> None
    assert sem_image.bit_depth == 16


def test_track_reads_arrays_with_a_row_stride_in_place():
    """A crop of a wider array (row stride > width) is read in place and tracks like a copy."""
    sem = small_sem()
    scan = sem.scan()
    camera = sem.camera()
    initial = [p for _, p in sem.ground_truth(scan.mid_time_s)]
    wide = np.zeros((500, 600), dtype=np.uint16)
    wide[:, :500] = scan.image
    view = wide[:, :500]
    assert not view.flags.c_contiguous
    a = semvis.Tracker(camera, sem.body_meshes, initial).track(view)
    b = semvis.Tracker(camera, sem.body_meshes, initial).track(np.ascontiguousarray(view))
    for x, y in zip(a.bodies, b.bodies):
        np.testing.assert_array_equal(x.pose.matrix(), y.pose.matrix())
