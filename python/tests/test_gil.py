"""Long calls release the GIL: a second Python thread makes progress while they run.

The evidence is the object's `busy` flag, which is set only inside the C++ call, after the GIL
is released: a second thread that sees it set ran Python code while the call was running. Were
the GIL held, no other thread could run between setting and clearing it."""

import threading

import semvis
from conftest import SOURCE_DIR


def iterations_while_busy(obj, call):
    """Iterations of a Python loop in a second thread that found `obj` busy during `call`."""
    seen = [0]
    done = threading.Event()

    def watch():
        while not done.is_set():
            if obj.busy:
                seen[0] += 1

    watcher = threading.Thread(target=watch)
    watcher.start()
    try:
        call()
    finally:
        done.set()
        watcher.join()
    return seen[0]


def simulator():
    return semvis.SimulatedSem.from_scenario(str(SOURCE_DIR / "scenarios" / "gripper_rectangle.json"),
                                             speed_m_per_s=0.0)


def test_track_releases_the_gil():
    sem = simulator()
    scan = sem.scan()
    tracker = semvis.Tracker(sem.camera(), sem.body_meshes, [p for _, p in sem.ground_truth(scan.mid_time_s)])
    assert not tracker.busy

    def track_twenty():
        for _ in range(20):
            tracker.track(scan)

    # Any iteration that saw the flag proves the point; 10 leaves room for a loaded machine
    # (the 20 tracks take about 30 ms; an idle machine counts thousands).
    assert iterations_while_busy(tracker, track_twenty) >= 10
    assert not tracker.busy


def test_scan_releases_the_gil():
    sem = simulator()
    assert iterations_while_busy(sem, lambda: [sem.scan() for _ in range(2)]) >= 10


def test_a_second_track_on_the_same_tracker_is_refused_not_raced():
    sem = simulator()
    scan = sem.scan()
    tracker = semvis.Tracker(sem.camera(), sem.body_meshes, [p for _, p in sem.ground_truth(scan.mid_time_s)])
    outcomes = []

    def track():
        try:
            for _ in range(3):
                tracker.track(scan)
            outcomes.append("ok")
        except RuntimeError as e:
            assert "already tracking" in str(e)
            outcomes.append("refused")

    threads = [threading.Thread(target=track) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(outcomes) == 4 and "ok" in outcomes  # never a crash; each call tracks or is refused
