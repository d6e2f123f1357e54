"""``make bench``: run every benchmark and write docs/benchmarks.md with the machine facts.

Each benchmark measures its baseline in the same run and reports a ratio. Run it on an idle
machine: other jobs on the 2 cores make every number meaningless.
"""

from __future__ import annotations

import datetime
import os
import platform
import sys
import tempfile
from pathlib import Path

import av
import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import bench_convert  # noqa: E402
import bench_ik  # noqa: E402
import bench_loader  # noqa: E402
import bench_sim  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine() -> str:
    return "\n".join([
        f"- date: {datetime.date.today().isoformat()}",
        f"- CPU: {cpu_model()}, {os.cpu_count()} cores; {platform.system()} {platform.machine()}",
        f"- Python {platform.python_version()}, numpy {np.__version__}, OpenCV {cv2.__version__}, PyAV {av.__version__}",
    ])  # fmt: skip


def main() -> int:
    work = Path(tempfile.gettempdir()) / "dobbe_bench"
    sections = [
        bench_convert.markdown(bench_convert.run(work / "convert")),
        bench_sim.markdown(bench_sim.run(work / "sim")),
        bench_ik.markdown(bench_ik.run()),
        bench_loader.markdown(bench_loader.run(work / "loader")),
    ]
    text = "# Benchmarks\n\nWritten by `make bench`; numbers from one run on this machine:\n\n" + machine()
    text += "\n\n" + "\n".join(sections)
    (ROOT / "docs" / "benchmarks.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
