"""Our hardware code and its fakes call only what the real ``hello-robot-stretch-body==0.7.31`` and
``record3d==1.4.1`` offer: every attribute, method signature, status key and parameter key the backend, the
camera or a fake uses is looked up in ``tests/fakes/hardware_api.json``, which ``scripts/hardware_api.py``
generates from the real wheels (committed, so this runs without network)."""

from __future__ import annotations

import inspect
import json
import os
import subprocess
import sys
import time
import types
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from fakes import record3d as fake_record3d
from fakes import stretch_body as fake_stretch_body

from robot_server.cameras.record3d import Record3DCamera
from robot_server.interfaces import RobotStopped
from robot_server.robots.stretch import StretchBodyConfig, StretchBodyRobot

ROOT = Path(__file__).resolve().parent.parent
API_FILE = ROOT / "tests" / "fakes" / "hardware_api.json"
FAKES = {**fake_stretch_body.REAL_CLASSES, **fake_record3d.REAL_CLASSES}


# ---------------------------------------------------------------- the real API, from the generated list


@cache
def api() -> dict:
    return json.loads(API_FILE.read_text())


def _package(qualname: str) -> dict:
    return api()[qualname.split(".", 1)[0]]


@cache
def real_class(qualname: str) -> dict:
    """Methods, attributes and status keys of a real class with what it inherits."""
    classes = _package(qualname)["classes"]
    own = classes[qualname]
    methods, attributes, status = {}, set(), set()
    for base in reversed(own["bases"]):
        inherited = real_class(base)
        methods.update(inherited["methods"])
        attributes |= inherited["attributes"]
        status |= inherited["status_keys"]
    methods.update(own["methods"])
    return {"methods": methods, "attributes": attributes | set(own["attributes"]),
            "status_keys": status | set(own["status_keys"])}  # fmt: skip


def signature(params: list[str]) -> inspect.Signature:
    kinds = inspect.Parameter
    out = []
    for p in params:
        default = p.endswith("=")
        p = p.rstrip("=")
        if p.startswith("**"):
            out.append(kinds(p[2:], kinds.VAR_KEYWORD))
        elif p.startswith("*"):
            out.append(kinds(p[1:], kinds.VAR_POSITIONAL))
        elif p.startswith("kw:"):
            out.append(kinds(p[3:], kinds.KEYWORD_ONLY, default=None if default else kinds.empty))
        elif p.startswith("/"):
            out.append(kinds(p[1:], kinds.POSITIONAL_ONLY, default=None if default else kinds.empty))
        else:
            out.append(kinds(p, kinds.POSITIONAL_OR_KEYWORD, default=None if default else kinds.empty))
    return inspect.Signature(out)


def violations(usage: list[tuple]) -> list[str]:
    """What in ``usage`` the real libraries lack: ``(real class, "attr", name)``, ``(real class, "call", name,
    args, kwargs)`` (args without self; static methods and constructors as named), ``(real class, "status"|
    "param", key)``."""
    found = []
    for entry in usage:
        qualname, kind, name = entry[:3]
        real = real_class(qualname)
        if kind == "attr" and name not in real["methods"] and name not in real["attributes"]:
            found.append(f"{qualname} has no attribute {name!r}")
        elif kind == "call":
            params = real["methods"].get(name)
            if params is None:
                found.append(f"{qualname} has no method {name!r}")
                continue
            sig = signature(params)
            bound_self = bool(params) and params[0].lstrip("/") == "self"
            try:
                sig.bind(*((None,) if bound_self else ()), *entry[3], **entry[4])
            except TypeError as e:
                found.append(f"{qualname}.{name}{tuple(entry[3])} {entry[4] or ''}: {e} (real: {sig})")
        elif kind == "status" and name not in real["status_keys"]:
            found.append(f"{qualname}.status has no key {name!r}")
        elif kind == "param" and name not in _package(qualname)["param_keys"]:
            found.append(f"{qualname}.params has no key {name!r}")
    return found


# ---------------------------------------------------------------- recording what our code touches


class Traced:
    """Stands in front of a fake object and records every attribute, call and status/params key used."""

    def __init__(self, target, real: str, usage: list):
        object.__setattr__(self, "_target", target)
        object.__setattr__(self, "_real", real)
        object.__setattr__(self, "_usage", usage)

    def __getattr__(self, name):
        value = getattr(self._target, name)
        if callable(value) and not isinstance(value, type):
            return self._method(name, value)
        self._usage.append((self._real, "attr", name))
        return _wrap(value, self._usage, self._real, name)

    def __setattr__(self, name, value):
        self._usage.append((self._real, "attr", name))
        setattr(self._target, name, value)

    def _method(self, name, method):
        def call(*args, **kwargs):
            self._usage.append((self._real, "call", name, args, kwargs))
            return _wrap(method(*args, **kwargs), self._usage)

        return call


class TracedDict(dict):
    def __init__(self, target: dict, real: str, kind: str, usage: list):
        super().__init__(target)
        self._target, self._real, self._kind, self._usage = target, real, kind, usage

    def __getitem__(self, key):
        self._usage.append((self._real, self._kind, key))
        return self._target[key]

    def get(self, key, default=None):
        self._usage.append((self._real, self._kind, key))
        return self._target.get(key, default)

    def __setitem__(self, key, value):
        self._usage.append((self._real, self._kind, key))
        self._target[key] = value


class TracedClass:
    """A fake class as the module offers it: construction and static methods are recorded."""

    def __init__(self, cls: type, usage: list):
        self._cls, self._usage, self._real = cls, usage, FAKES[cls]

    def __call__(self, *args, **kwargs):
        self._usage.append((self._real, "call", "__init__", args, kwargs))
        return Traced(self._cls(*args, **kwargs), self._real, self._usage)

    def __getattr__(self, name):
        value = getattr(self._cls, name)

        def call(*args, **kwargs):
            self._usage.append((self._real, "call", name, args, kwargs))
            return _wrap(value(*args, **kwargs), self._usage)

        return call if callable(value) else value


def _wrap(value, usage: list, owner: str | None = None, name: str | None = None):
    if type(value) in FAKES:
        return Traced(value, FAKES[type(value)], usage)
    if isinstance(value, list):
        return [_wrap(v, usage) for v in value]
    if isinstance(value, dict) and name in ("status", "params"):
        return TracedDict(value, owner, "status" if name == "status" else "param", usage)
    return value


def traced_module(name: str, classes: dict[str, type], usage: list) -> types.ModuleType:
    module = types.ModuleType(name)
    for attr, cls in classes.items():
        setattr(module, attr, TracedClass(cls, usage))
    return module


# ---------------------------------------------------------------- the fakes themselves


def fake_methods(cls: type) -> dict[str, inspect.Signature]:
    """Public methods a fake class defines for the real API (test controls excluded)."""
    controls = set(getattr(cls, "TEST_CONTROLS", ()))
    out = {}
    for klass in cls.__mro__:
        if klass is object:
            continue
        for name, value in vars(klass).items():
            if name.startswith("_") and name != "__init__" or name in controls or name in out:
                continue
            if isinstance(value, staticmethod):
                out[name] = inspect.signature(value.__func__)
            elif inspect.isfunction(value):
                out[name] = inspect.signature(value)
    return out


def fake_violations(cls: type, real: str) -> list[str]:
    found = []
    methods = real_class(real)["methods"]
    for name, sig in fake_methods(cls).items():
        if name == "__init__":
            continue  # fakes are built by the fake module (Robot() has the real, empty, signature: checked on use)
        if name not in methods:
            found.append(f"fake {cls.__name__}.{name}: {real} has no method {name!r}")
            continue
        ours = [(p.name, p.kind, p.default is not p.empty) for p in sig.parameters.values()]
        theirs = [(p.name, p.kind, p.default is not p.empty) for p in signature(methods[name]).parameters.values()]
        if ours != theirs:
            found.append(f"fake {cls.__name__}.{name}{sig} differs from the real {name}{signature(methods[name])}")
    return found


def test_every_fake_method_is_the_real_one_with_its_signature():
    problems = [p for cls, real in FAKES.items() for p in fake_violations(cls, real)]
    assert problems == []
    assert len(fake_methods(fake_stretch_body.Robot)) >= 8 and len(fake_methods(fake_record3d.Record3DStream)) >= 10


def test_a_fake_that_invents_a_name_or_a_signature_fails():
    class InventedGripper(fake_stretch_body.StretchGripper):
        def move_to_pct(self, pct):  # no such method in stretch_body
            pass

        def move_to(self, pct, speed=None):  # the real one is move_to(self, pct, v_r=None, a_r=None)
            pass

    problems = fake_violations(InventedGripper, "stretch_body.stretch_gripper.StretchGripper3")
    assert any("no method 'move_to_pct'" in p for p in problems)
    assert any("move_to" in p and "differs" in p for p in problems)


# ---------------------------------------------------------------- what the backend and the camera use


def stretch_usage(monkeypatch) -> list[tuple]:
    """Drive the stretch backend through everything it does, over a traced fake."""
    usage: list[tuple] = []
    package = fake_stretch_body.module()
    package.robot = traced_module("stretch_body.robot", {"Robot": fake_stretch_body.Robot}, usage)
    monkeypatch.setitem(sys.modules, "stretch_body", package)
    monkeypatch.setitem(sys.modules, "stretch_body.robot", package.robot)
    robot = StretchBodyRobot(StretchBodyConfig(start_offsets=((0.0, 0.0), (0.02, 0.02))))
    world = robot.robot._target.world
    world.pitch_sag = 0.04
    assert robot.command({"base_x": -0.02, "lift": 0.65, "arm": 0.12, "wrist_yaw": 0.2, "wrist_pitch": -0.3,
                          "wrist_roll": 0.1, "gripper": 0.3}, 10.0).reached  # fmt: skip
    assert robot.command({"gripper": -0.1}, 10.0).reached
    robot.hold()
    assert robot.home(10.0).reached
    robot.start(1)
    world.runstop = True
    time.sleep(0.1)  # the next status refresh (25 Hz) reports it
    with pytest.raises(RobotStopped):
        robot.joints()
    robot.close()
    return usage


def test_the_stretch_backend_uses_only_what_stretch_body_has(monkeypatch):
    usage = stretch_usage(monkeypatch)
    kinds = {entry[1] for entry in usage}
    assert kinds == {"attr", "call", "status", "param"}
    touched = {(entry[0].rsplit(".", 1)[1], entry[2]) for entry in usage}
    for expected in [("Robot", "__init__"), ("Robot", "startup"), ("Robot", "is_homed"), ("Robot", "push_command"),
                     ("Base", "translate_by"), ("PrismaticJoint", "move_to"), ("Stepper", "is_mg_moving"),
                     ("EOA_Wrist_DW3_Tool_SG3", "move_to"), ("StretchGripper3", "pos_pct"),
                     ("StretchGripper3", "gripper_conversion"), ("GripperConversion", "finger_to_robotis"),
                     ("Pimu", "runstop_event"), ("WristPitch", "timestamp_pc"), ("Robot", "stop"),
                     ("StretchGripper3", "disable_torque_on_stop")]:  # fmt: skip
        assert expected in touched, expected
    assert violations(usage) == []


def test_the_record3d_camera_uses_only_what_record3d_has(monkeypatch):
    usage: list[tuple] = []
    classes = {"Record3DStream": fake_record3d.Record3DStream, "DeviceInfo": fake_record3d.DeviceInfo}
    monkeypatch.setitem(sys.modules, "record3d", traced_module("record3d", classes, usage))
    camera = Record3DCamera(0)
    stream = fake_record3d.Record3DStream.last
    stream.emit(np.zeros((640, 480, 3), np.uint8), np.ones((256, 192), np.float32),
                fake_record3d.IntrinsicMatrixCoeffs(500.0, 500.0, 240.0, 320.0))  # fmt: skip
    assert camera.read(1.0).intrinsics is not None
    camera.close()
    touched = {entry[2] for entry in usage}
    assert {"get_connected_devices", "__init__", "connect", "on_new_frame", "on_stream_stopped", "get_rgb_frame",
            "get_depth_frame", "get_intrinsic_mat", "get_device_type", "fx", "disconnect"} <= touched  # fmt: skip
    assert violations(usage) == []


def test_a_deliberately_wrong_name_or_signature_fails():
    stream, gripper = "record3d.Record3DStream", "stretch_body.stretch_gripper.StretchGripper3"
    wrong = [
        (stream, "call", "get_intrinsic_mat_coeffs", (), {}),  # the old camera's call: record3d has none
        ("stretch_body.robot.Robot", "call", "pull_status_now", (), {}),
        ("stretch_body.base.Base", "call", "translate_by", (0.1,), {"speed": 0.2}),  # the real kwarg is v_m
        ("stretch_body.prismatic_joint.PrismaticJoint", "call", "move_to", (), {}),  # x_m is required
        (gripper, "status", "position"),
        (gripper, "param", "torque_off_on_stop"),
        ("stretch_body.pimu.Pimu", "attr", "runstop"),
    ]
    found = violations(wrong)
    assert len(found) == len(wrong), found
    assert "no method 'get_intrinsic_mat_coeffs'" in found[0] and "v_m" in found[2]
    right = [(stream, "call", "get_intrinsic_mat", (), {}), ("stretch_body.base.Base", "call", "translate_by",
             (0.1,), {"v_m": 0.2}), (gripper, "status", "pos_pct"), (gripper, "param", "disable_torque_on_stop")]  # fmt: skip
    assert violations(right) == []


WHEELS = Path(os.environ.get("DOBBE_HARDWARE_WHEELS", "/tmp/wheels"))


@pytest.mark.skipif(not list(WHEELS.glob("hello_robot_stretch_body-0.7.31-*.whl")) or
                    not list(WHEELS.glob("record3d-1.4.1-*.whl")),
                    reason=f"the real wheels are not in {WHEELS} (pip download --no-deps "
                    "hello-robot-stretch-body==0.7.31 record3d==1.4.1 -d DIR; DOBBE_HARDWARE_WHEELS=DIR)")  # fmt: skip
def test_the_committed_list_is_what_the_script_reads_from_the_wheels(tmp_path):
    out = tmp_path / "api.json"
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "hardware_api.py"), str(WHEELS), "--out", str(out)],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert json.loads(out.read_text()) == api()
