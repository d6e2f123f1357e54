"""The LeRobot policy as a child process of ours: ``serve_lerobot.py`` run by the LeRobot venv's Python, one
observation per request over its stdin/stdout pipes (the protocol is in that file's docstring).

LeRobot 0.4.4 pins torch < 2.11 and its torchvision builds do not load beside another torch, so its policy cannot
be imported into this process. The pipe and our preprocessing took 2.4 ms a step beside ACT's own 135 ms on one
CPU thread (docs/results.md, "LeRobot ACT beside it").
"""

from __future__ import annotations

import json
import os
import select
import subprocess
import tempfile
import threading
import weakref
from pathlib import Path

import numpy as np
import torch
from torch import nn

SERVER = Path(__file__).with_name("serve_lerobot.py")
REPO = Path(__file__).resolve().parents[3]


class LeRobotUnavailable(RuntimeError):
    """The LeRobot process cannot be started, died, or gave no answer in time."""


def lerobot_python(configured: str | None = None) -> Path:
    """The LeRobot venv's Python: ``configured``, else ``$LEROBOT_VENV/bin/python``, else ``.venv-lerobot``'s."""
    if configured:
        return Path(configured)
    venv = os.environ.get("LEROBOT_VENV")
    return (Path(venv) if venv else REPO / ".venv-lerobot") / "bin" / "python"


def _stop(proc: subprocess.Popen, log) -> None:
    if proc.poll() is None:
        try:
            proc.stdin.write(b'{"op": "close"}\n')
            proc.stdin.flush()
            proc.wait(timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            proc.kill()
            proc.wait()
    log.close()


class LeRobotProcess(nn.Module):
    """A module without parameters (``policy.runtime.load`` moves and evaluates it like any network) whose
    ``select_action(image (1, 3, H, W) in [0, 1])`` is the LeRobot policy's ``select_action`` in the child, its
    action de-normalized by LeRobot's post-processor; ``reset()`` is its ``policy.reset()``; calling the module
    gives each frame's first chunk row without that memory. The child holds one episode's memory, so one actor
    drives it at a time."""

    def __init__(self, pretrained: str | os.PathLike, python: str | os.PathLike, threads: int = 1,
                 timeout_s: float = 60.0, start_timeout_s: float = 600.0) -> None:  # fmt: skip
        super().__init__()
        self.pretrained, self.python, self.timeout_s = Path(pretrained), Path(python), float(timeout_s)
        if not self.python.is_file():
            raise LeRobotUnavailable(f"no LeRobot Python at {self.python}: install lerobot==0.4.4 into a venv of its "
                                     "own (make test-lerobot does) or set $LEROBOT_VENV")  # fmt: skip
        self._lock = threading.Lock()
        self._log = tempfile.TemporaryFile()  # the child's stderr, quoted when it fails
        env = os.environ | {"HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1", "OMP_NUM_THREADS": str(threads)}
        self._proc = subprocess.Popen([str(self.python), str(SERVER), str(self.pretrained), "--threads", str(threads)],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._log, env=env)  # fmt: skip
        self._finalizer = weakref.finalize(self, _stop, self._proc, self._log)
        self.info = self._answer(start_timeout_s)
        if not self.info.get("ready"):
            self.close()
            raise LeRobotUnavailable(f"{self.pretrained}: the LeRobot process did not start: {self.info}")
        self.steps_ms: list[float] = []  # the child's own compute time per step, without the pipe

    def _stderr_tail(self) -> str:
        self._log.seek(0)
        return self._log.read().decode(errors="replace")[-2000:]

    def _answer(self, timeout_s: float) -> dict:
        out = self._proc.stdout
        ready, _, _ = select.select([out], [], [], timeout_s)
        line = out.readline() if ready else b""
        if not line:
            if ready:  # end of file: the child is gone, or going
                try:
                    self._proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    pass
            dead = self._proc.poll() is not None
            what = f"exited with code {self._proc.returncode}" if dead else f"gave no answer in {timeout_s:.0f} s"
            raise LeRobotUnavailable(f"{self.pretrained}: the LeRobot process {what}:\n{self._stderr_tail()}")
        answer = json.loads(line)
        if "error" in answer:
            raise LeRobotUnavailable(f"{self.pretrained}: LeRobot failed: {answer['error']}")
        return answer

    def _request(self, header: dict, data: bytes = b"") -> dict:
        with self._lock:
            if self._proc.poll() is not None:
                raise LeRobotUnavailable(f"{self.pretrained}: the LeRobot process has exited:\n{self._stderr_tail()}")
            self._proc.stdin.write(json.dumps(header).encode() + b"\n" + data)
            self._proc.stdin.flush()
            return self._answer(self.timeout_s)

    def reset(self) -> None:
        self._request({"op": "reset"})

    def _frame(self, op: str, image: torch.Tensor) -> torch.Tensor:
        frame = np.ascontiguousarray(image.detach().cpu().float().numpy(), dtype="<f4")
        if frame.ndim != 4 or frame.shape[0] != 1:
            raise ValueError(f"one frame (1, 3, H, W) at a time, got {tuple(frame.shape)}")
        answer = self._request({"op": op, "shape": list(frame.shape), "nbytes": frame.nbytes}, frame.tobytes())
        self.steps_ms.append(float(answer["ms"]))
        return torch.tensor(answer["action"], dtype=torch.float32)

    def select_action(self, image: torch.Tensor) -> torch.Tensor:
        """This episode's next action (ACT's temporal ensembling over the chunks since ``reset``)."""
        return self._frame("step", image)

    def forward(self, image: torch.Tensor, depth16: torch.Tensor | None = None) -> torch.Tensor:
        """Without a memory: each frame on its own, the first row of its chunk; the episode's memory is untouched."""
        return torch.stack([self._frame("first", frame[None]) for frame in image])

    def close(self) -> None:
        self._finalizer()
