"""``make bench``: run every benchmark and write docs/benchmarks.md with the machine facts.

Each benchmark measures its baseline in the same run and reports a ratio. Run it on an idle
machine: other jobs on the 2 cores make every number meaningless.
"""

from __future__ import annotations

import argparse
import datetime
import importlib
import importlib.metadata
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import av
import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

ROOT = Path(__file__).resolve().parent.parent
MARK = "<<<benchmark markdown>>>\n"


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
        f"- Python {platform.python_version()}, numpy {np.__version__}, OpenCV {cv2.__version__}, PyAV {av.__version__}, "
        f"torch {importlib.metadata.version('torch')}, MuJoCo {importlib.metadata.version('mujoco')}",
    ])  # fmt: skip


BENCHMARKS = {  # name -> (module, needs a work folder)
    "convert": ("bench_convert", True),
    "sim": ("bench_sim", True),
    "ik": ("bench_ik", False),
    "loop": ("bench_loop", False),
    "loader": ("bench_loader", True),
    "pretrain": ("bench_pretrain", True),
    "train": ("bench_train", True),
    "infer": ("bench_infer", False),
    "chunk_step": ("bench_chunk_step", False),
}


def run_one(name: str, work: Path) -> str:
    """One benchmark in this process; returns its markdown section."""
    module_name, needs_dir = BENCHMARKS[name]
    module = importlib.import_module(module_name)
    return module.markdown(module.run(work / name) if needs_dir else module.run())


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description="make bench: run every benchmark and write docs/benchmarks.md")
    p.add_argument("--only", nargs="+", choices=list(BENCHMARKS), metavar="NAME",
                   help=f"run only these ({', '.join(BENCHMARKS)}); printed, and written only with --out")  # fmt: skip
    p.add_argument("--out", type=Path, help="markdown file to write (default docs/benchmarks.md for a full run)")
    p.add_argument("--one", choices=list(BENCHMARKS), help=argparse.SUPPRESS)  # internal: one benchmark, this process
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    if args.one:
        print(MARK + run_one(args.one, Path(tempfile.gettempdir()) / "dobbe_bench"))
        return 0
    sections = []
    for name in args.only or BENCHMARKS:  # each in a fresh process: no state (GL contexts, thread pools) leaks
        print(f"bench: {name} ...", file=sys.stderr, flush=True)
        done = subprocess.run([sys.executable, __file__, "--one", name], capture_output=True, text=True)
        if done.returncode != 0:
            print(done.stderr[-4000:], file=sys.stderr)
            return done.returncode
        sections.append(done.stdout.split(MARK, 1)[1])
    text = "# Benchmarks\n\nWritten by `make bench`; numbers from one run on this machine:\n\n" + machine()
    text += "\n\n" + "\n".join(sections)
    out = args.out or (None if args.only else ROOT / "docs" / "benchmarks.md")  # a partial run keeps the full file
    if out is not None:
        out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
