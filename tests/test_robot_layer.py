"""The robot layer the robot's computer runs: no simulator in it, backends and cameras by type."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import robot_server
from hardware.stretch import COMMANDS, GRIPPER_RANGE, StretchJointState
from robot_server import registry

ROOT = Path(__file__).resolve().parent.parent
SIM_MODULES = (
    "robot_server.robots.sim",
    "robot_server.robots.sim.robot",
    "robot_server.cameras.sim",
    "robot_server.cameras.sim.camera",
)  # the robot and camera that bring the simulator


def robot_server_modules() -> list[str]:
    package = Path(robot_server.__file__).parent
    names = []
    for path in sorted(package.rglob("*.py")):
        parts = path.relative_to(package.parent).with_suffix("").parts
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def test_importing_the_robot_layer_loads_no_simulator():
    modules = [m for m in robot_server_modules() if m not in SIM_MODULES]
    assert "robot_server.robots.stretch" in modules and "robot_server.cameras.record3d" in modules
    code = (
        "import importlib, json, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        "import hardware.stretch, hardware.stretch.urdf\n"
        "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in ('sim', 'mujoco'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def test_the_sim_backend_is_what_brings_the_simulator():
    """The subprocess check above would pass vacuously if the sim backend no longer imported sim."""
    code = f"import sys, {SIM_MODULES[0]}; print('mujoco' in sys.modules and 'sim' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.stdout.strip() == "True", out.stderr[-2000:]


def test_the_registry_names_every_type_and_refuses_unknown_ones():
    assert set(registry.ROBOTS) >= {"sim", "stretch"} and set(registry.CAMERAS) >= {"sim", "record3d", "replay"}
    with pytest.raises(ValueError, match="robot must be one of .*'sim'.*'stretch'.*got 'stretch9'"):
        registry.make_robot({"robot": "stretch9"})
    with pytest.raises(ValueError, match="camera must be one of .*or auto, got 'kinect'"):
        registry.make_camera({"camera": "kinect"}, registry.RobotSetup(robot=None, default_camera="sim"))
    with pytest.raises(ValueError, match="package.module:function"):
        registry.register_camera("d405", "robot_server.cameras.d405")


def test_a_registered_camera_is_built_by_its_type(monkeypatch):
    monkeypatch.setitem(registry.CAMERAS, "echo", "test_robot_layer:EchoCamera")
    setup = registry.RobotSetup(robot="the robot", default_camera="echo")
    camera = registry.make_camera({"camera": "auto", "camera_device": 3}, setup)
    assert isinstance(camera, EchoCamera) and camera.args == ({"camera": "auto", "camera_device": 3}, setup)


class EchoCamera:
    def __init__(self, *args):
        self.args = args


def test_the_description_is_the_one_the_simulator_uses():
    from sim.stretch import model

    assert model.StretchJointState is StretchJointState and model.GRIPPER_RANGE is GRIPPER_RANGE
    assert model.ACTUATORS == COMMANDS
