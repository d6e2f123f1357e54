"""Shared test helpers: synthetic recordings and archive surgery for bad-input cases; the robot-server tests'
simulated Stretch (``kin``, ``env``: module-scoped, a test module may define its own)."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import pytest
from stick_data_sim import sim_dataset  # noqa: F401  session fixture of the stick_data export/import/view/check tests

import sim  # noqa: F401  first: chooses MuJoCo's offscreen GL backend before any test imports mujoco
from robot_server.kinematics import StretchKinematics
from sim.robot_env import StretchEnv
from stick_data import synthetic
from stick_data.convert import ConvertOptions

SMALL = dict(rgb_size=(640, 360), n_frames=24)


def make(path: Path, **kw) -> synthetic.SyntheticRecording:
    return synthetic.make_recording(path, **{**SMALL, **kw})


def rewrite_zip(src: Path, dst: Path, drop=(), replace=None, metadata_edit=None) -> Path:
    """Copy an archive, dropping members, replacing some bytes, or editing the metadata dict."""
    replace = replace or {}
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_STORED) as zout:
        for name in zin.namelist():
            if name in drop:
                continue
            data = replace.get(name, zin.read(name))
            if name == "metadata" and metadata_edit is not None:
                md = json.loads(data)
                metadata_edit(md)
                data = json.dumps(md).encode()
            zout.writestr(name, data)
    return dst


def options(out: Path, **kw) -> ConvertOptions:
    base = dict(out=out, task="Drawer_Opening", home="Home1", env="Env1", gripper_from_metadata=True)
    return ConvertOptions(**{**base, **kw})


@pytest.fixture(scope="session")
def landscape_recording(tmp_path_factory) -> synthetic.SyntheticRecording:
    return make(tmp_path_factory.mktemp("rec") / "land.r3d", seed=11)


@pytest.fixture(scope="module")
def kin():
    return StretchKinematics()


@pytest.fixture(scope="module")
def env():
    """One drawer_open scene at 160x120 for a module's tests (each resets it to the start it needs)."""
    with StretchEnv("drawer_open", seed=0, rgb_size=(160, 120)) as e:
        yield e
