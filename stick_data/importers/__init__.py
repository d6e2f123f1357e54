"""``stick-data import``: trajectories written by other tools -> our HoNY layout, validated as they go.

Importers register by layout name (``dobbe``, ``stretch_ai``, ``lerobot``); each finds its units of
work under a source folder and turns one into a ``TrajectoryData``, which ``writer`` validates and
publishes atomically. Bad input fails that one trajectory with a one-line reason naming the file;
the batch goes on and nothing half-written is left behind.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from ..progress import progress_bar
from .base import IMPORTERS, Importer, ImportOptions, Skipped
from .writer import ImportFailure, write_trajectory

DETECTION_ORDER = ("lerobot", "stretch_ai", "dobbe")  # most specific first: a dobbe folder is the loosest match


def detect_layout(src: Path) -> str | None:
    for name in DETECTION_ORDER:
        if IMPORTERS[name].detect(src):
            return name
    return None


@dataclass
class ImportResult:
    source: str
    status: str  # "imported" | "skipped" | "failed"
    output: str | None = None
    frames: int = 0
    message: str = ""


def import_one(importer: Importer, unit, src: Path, options: ImportOptions) -> ImportResult:
    result = ImportResult(importer.describe(unit), "failed")
    try:
        data = importer.load(unit, src, options)
        result.output = str(data.key.folder(options.out))
        write_trajectory(data, options.out, options.overwrite)
        result.status, result.frames = "imported", len(data.rel)
    except FileExistsError as e:
        result.status, result.message = "skipped", f"{e} already exists (--overwrite to replace it)"
    except Skipped as e:
        result.status, result.message = "skipped", str(e)
    except (ImportFailure, OSError) as e:
        result.message = str(e) if isinstance(e, ImportFailure) else f"{getattr(e, 'filename', '')}: {e.strerror or e}"
    except Exception as e:  # a bug or unforeseen damage: still only this trajectory fails
        result.message = f"{result.source}: unexpected {type(e).__name__}: {e}"
    return result


def import_source(
    src: str | Path, layout_name: str, options: ImportOptions, progress: bool = True
) -> list[ImportResult]:
    src = Path(src)
    importer = IMPORTERS[layout_name]
    try:
        units = importer.find(src)
    except ImportFailure as e:
        return [ImportResult(str(src), "failed", message=str(e))]
    if not units:
        return [ImportResult(str(src), "failed", message=f"{src}: no {layout_name} trajectories found")]
    bar = progress_bar(units, unit="traj", desc="import", disable=not progress)
    return [import_one(importer, unit, src, options) for unit in bar]


def summarize(results: list[ImportResult], seconds: float) -> str:
    counts = {s: sum(r.status == s for r in results) for s in ("imported", "skipped", "failed")}
    frames = sum(r.frames for r in results)
    lines = [f"{counts['imported']} imported, {counts['skipped']} skipped, {counts['failed']} failed "
             f"({frames} frames in {seconds:.1f} s)"]  # fmt: skip
    lines += [f"  {r.status}  {r.message}" for r in results if r.status != "imported"]
    return "\n".join(lines)


# ---------------------------------------------------------------- CLI


def register(sub: argparse._SubParsersAction) -> None:
    from . import dobbe, lerobot, stretch_ai  # noqa: F401  each registers its importer

    p = sub.add_parser(
        "import",
        help="import trajectories of other layouts (original Dobb-E, stretch_ai, LeRobot v3.0)",
        description="Import trajectory folders written by the original Dobb-E scripts, stretch_ai recordings "
        "or a LeRobot v3.0 dataset into ROOT/TASK/HOME/ENV[_val]/<name>/, validating each. Exit code 0 only "
        "if nothing failed.",
    )
    p.add_argument("source", type=Path, metavar="SOURCE", help="folder to import from")
    p.add_argument("--out", type=Path, required=True, metavar="ROOT", help="dataset root to write into")
    p.add_argument("--from", dest="layout", choices=["auto", *sorted(IMPORTERS)], default="auto",
                   help="source layout (default: detected)")  # fmt: skip
    p.add_argument("--task", help="task folder name (for sources not laid out as <Task>/<Home>/<Env>/<name>)")
    p.add_argument("--home", help="home folder name (likewise)")
    p.add_argument("--env", help="environment folder name (likewise)")
    p.add_argument("--val", action="store_true", help="write into ENV_val")
    p.add_argument("--axis-change", choices=["portrait", "landscape"],
                   help="dobbe: how the phone was held, for folders that do not say (default portrait, as the original HoNY data)")  # fmt: skip
    p.add_argument("--include-failures", action="store_true", help="stretch_ai: also import demos marked Failure")
    p.add_argument("--overwrite", action="store_true", help="replace trajectories that already exist")
    p.add_argument("--json", action="store_true", help="print one JSON result per trajectory on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if not args.source.exists():
        print(f"stick-data import: {args.source}: not found", file=sys.stderr)
        return 2
    name = detect_layout(args.source) if args.layout == "auto" else args.layout
    if name is None:
        print(f"stick-data import: {args.source}: no known layout found (use --from)", file=sys.stderr)
        return 2
    options = ImportOptions(out=args.out, task=args.task, home=args.home, env=args.env, val=args.val,
                            overwrite=args.overwrite, include_failures=args.include_failures,
                            axis_change=args.axis_change)  # fmt: skip
    t0 = time.perf_counter()
    results = import_source(args.source, name, options, progress=not args.quiet)
    if args.json:
        for r in results:
            print(json.dumps(asdict(r)))
    print(summarize(results, time.perf_counter() - t0), file=sys.stderr if args.json else sys.stdout)
    return 1 if any(r.status == "failed" for r in results) else 0
