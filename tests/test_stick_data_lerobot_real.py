"""Real LeRobot reads every item of a ``stick-data export-lerobot`` dataset: ``lerobot==0.4.4`` (the
last release for Python 3.11) installed from PyPI, as a new user installs it, into a virtual
environment of its own, then ``LeRobotDataset(repo_id, root=OUT/repo_id)`` with the PyAV decoder
loads every frame of both videos.

LeRobot pins torch < 2.11 beside our 2.13 and PyPI's torchvision builds do not load beside another
torch, so it cannot share the project's environment: the venv holds LeRobot's own torch stack
(about 8 GB, several minutes to install cold). It is kept in ``.venv-lerobot`` (or ``$LEROBOT_VENV``)
and reused while it holds that release. Marked ``lerobot``, outside ``make test``: run it with
``make test-lerobot``. Nothing is downloaded at run time but the pip install (the hub is offline).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from stick_data import cli

pytestmark = [pytest.mark.lerobot, pytest.mark.timeout(3600)]

LEROBOT = "lerobot==0.4.4"
REPO_ID = "me/stick"
VENV = Path(os.environ.get("LEROBOT_VENV", Path(__file__).resolve().parents[1] / ".venv-lerobot"))

# Run by the LeRobot venv's Python: every item by index, as a training loop reads them.
READER = """
import json, sys
from pathlib import Path
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.datasets.video_utils import FrameTimestampError

root, repo_id = Path(sys.argv[1]), sys.argv[2]
ds = LeRobotDataset(repo_id, root=root, video_backend="pyav")
failed, shapes = [], {}
for i in range(len(ds)):
    try:
        item = ds[i]
    except FrameTimestampError:
        failed.append(i)
        continue
    for key in ds.meta.video_keys:
        shapes.setdefault(key, set()).add(tuple(item[key].shape))
print(json.dumps({"items": len(ds), "episodes": ds.num_episodes, "video_keys": ds.meta.video_keys,
                  "failed": failed, "shapes": {k: sorted(v) for k, v in shapes.items()}}))
"""


def lerobot_python() -> Path:
    """The venv's Python, installing LeRobot first unless the venv already holds that release."""
    python, stamp = VENV / "bin" / "python", VENV / ".lerobot-installed"
    if python.exists() and stamp.exists() and stamp.read_text() == LEROBOT:
        return python
    subprocess.run([sys.executable, "-m", "venv", "--clear", str(VENV)], check=True)
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--upgrade", "pip"], check=True)
    subprocess.run([str(python), "-m", "pip", "install", "-q", LEROBOT], check=True)
    stamp.write_text(LEROBOT)
    return python


def test_real_lerobot_reads_every_item_of_an_export(sim_dataset, tmp_path):
    python = lerobot_python()
    out = tmp_path / "lerobot"
    assert cli.main(["export-lerobot", str(sim_dataset), "--out", str(out), "--repo-id", REPO_ID, "--quiet"]) == 0
    root = out / REPO_ID
    info = json.loads((root / "meta/info.json").read_text())
    # Offline and with its own cache folder: nothing is fetched, nothing outside tmp_path is written.
    env = os.environ | {"HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1", "HF_HOME": str(tmp_path / "hf")}
    done = subprocess.run([str(python), "-c", READER, str(root), REPO_ID], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-4000:]
    read = json.loads(done.stdout.strip().splitlines()[-1])
    assert read["failed"] == [], f"{len(read['failed'])} of {read['items']} items: {read['failed'][:20]}"
    assert read["items"] == info["total_frames"] and read["episodes"] == info["total_episodes"]
    assert sorted(read["video_keys"]) == ["observation.images.depth", "observation.images.wrist"]
    # LeRobot 0.4.4 decodes every video to RGB, channels first (the depth codes come back as gray RGB).
    assert read["shapes"] == {"observation.images.wrist": [[3, 256, 256]], "observation.images.depth": [[3, 192, 256]]}
