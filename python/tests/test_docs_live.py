"""Docstrings on every binding, and the live loop from Python."""

import inspect

import numpy as np

import semvis
from conftest import SOURCE_DIR


def public_callables():
    for name in semvis.__all__:
        obj = getattr(semvis, name)
        if inspect.isclass(obj):
            yield name, obj
            for attr_name, attr in vars(obj).items():
                if not attr_name.startswith("_"):
                    yield f"{name}.{attr_name}", attr
        elif callable(obj):
            yield name, obj


def test_every_binding_has_a_docstring():
    missing = []
    for name, obj in public_callables():
        text = (obj.__doc__ or "").strip()  # a property's own doc, a function's with its signature
        # pybind11 puts the signatures first; a documented binding has text besides them.
        short = name.split(".")[-1]
        body = "\n".join(line for line in text.splitlines()
                         if not line.startswith((short + "(", "(", "Overloaded function", "1. ", "2. ")))
        if len(body.strip()) < 8:
            missing.append(name)
    assert not missing, f"without docstrings: {missing}"


def test_help_of_the_tracker_is_useful_on_its_own():
    text = semvis.Tracker.__doc__
    for word in ("camera_from_model", "metres", "initial_poses", "options", "GIL", "covariance"):
        assert word in text


def test_live_session_tracks_the_static_gripper():
    sem = semvis.SimulatedSem.from_scenario(str(SOURCE_DIR / "scenarios" / "gripper_rectangle.json"),
                                            speed_m_per_s=0.0)
    live = semvis.LiveSession(sem, {"charge_compute": False})
    steps = [live.step() for _ in range(3)]
    assert [s["frame"]["kind"] for s in steps] == ["full"] * 3
    errors = [p["error_px"] for s in steps for p in s["poses"]]
    assert len(errors) == 6 and max(errors) < 1.0
    assert all(p["result"].status == "ok" for s in steps for p in s["poses"])
    assert steps[1]["frame"]["t_s"] > steps[0]["frame"]["t_s"]
