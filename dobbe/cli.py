"""``dobbe``: the whole loop on the simulated home. ``demo`` (what ``make demo`` runs), ``eval`` (any checkpoint
on the simulated Stretch), ``suite`` (every task family -> docs/results.md), ``ablate NAME``."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .demo import DemoOptions, parse_size

RESULTS = Path(__file__).resolve().parent.parent / "docs" / "results.md"


def _options(args: argparse.Namespace) -> DemoOptions:
    return DemoOptions(task=args.task, demos=args.demos, seed=args.seed, epochs=args.epochs, starts=args.starts,
                       size=args.size, shadows=not args.no_shadows, encoder_weights=args.encoder_weights,
                       eval_seeds=tuple(args.eval_seeds or [args.seed]))  # fmt: skip


def _common(p: argparse.ArgumentParser, out: str) -> None:
    p.add_argument("--out", type=Path, default=Path(out), help=f"output folder (default {out})")
    p.add_argument("--task", default="drawer_open", help="simulated task (see `sim-stick tasks`)")
    p.add_argument("--demos", type=int, default=24, help="training demonstrations (default 24)")
    p.add_argument("--seed", type=int, default=0, help="scene seed of the demonstrations")
    p.add_argument("--eval-seeds", type=int, nargs="+", default=None,
                   help="scene seeds to evaluate on (default: the demonstrations' --seed)")  # fmt: skip
    p.add_argument("--epochs", type=int, default=None, help="override the cpu config's epochs")
    p.add_argument("--starts", type=int, default=10, help="evaluation starts per seed (default 10)")
    p.add_argument("--size", default="640x480", help="camera RGB size (default 640x480)")
    p.add_argument("--no-shadows", action="store_true", help="render without shadows (faster)")
    p.add_argument("--encoder-weights", type=Path, default=None, help="HPR encoder to fine-tune from")


def main(argv: list[str] | None = None) -> int:
    from .claims import CLAIMS
    from .demo import __doc__ as demo_doc
    from .experiments import ABLATIONS
    from .trials import HARDER_CELL

    p = argparse.ArgumentParser(prog="dobbe", description="The Dobb-E loop on the simulated home.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    d = sub.add_parser("demo", help="record -> dataset -> policy -> robot-server on the simulated Stretch",
                       description=demo_doc, formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    _common(d, "runs/demo")
    d.add_argument("--conditions", default=None, metavar="CELL[,CELL...]",
                   help=f"also evaluate on 'another day' cells, e.g. {HARDER_CELL} (the harder default), beside the "
                        "nominal starts; the JSON keeps the nominal success_rate and adds 'conditions'")  # fmt: skip
    d.add_argument("--episodes", type=int, default=None, help="episodes per condition cell (default 50)")
    e = sub.add_parser("eval", help="evaluate a checkpoint on the simulated Stretch from the 10 starts")
    e.add_argument("checkpoint", type=Path)
    e.add_argument("--task", default="drawer_open")
    e.add_argument("--starts", type=int, default=10)
    e.add_argument("--seeds", type=int, nargs="+", default=None,
                   help="scene seeds (default: the scene the checkpoint's demonstrations were recorded in, else 0)")  # fmt: skip
    e.add_argument("--out", type=Path, default=None, help="episode logs and report folder (default: none)")
    e.add_argument("--size", default="640x480")
    e.add_argument("--backend", default="auto", choices=("auto", "torch", "onnx", "onnx-int8", "torch-bf16"),
                   help="policy.runtime.BACKENDS (auto: the fastest measured within bound, see policy-quantize)")  # fmt: skip
    e.add_argument("--depth-faults", default=None, choices=("lidar", "reflective"))
    e.add_argument("--conditions", default=None, metavar="NAME[,NAME...]|all",
                   help="'another day' conditions (sim.conditions; NAME@SEVERITY, A+B composes, 'all': nominal and "
                        "each one): --episodes per condition, resumable, a table with 95 %% Wilson intervals")  # fmt: skip
    e.add_argument("--episodes", type=int, default=None, help="episodes per condition (default 50)")
    e.add_argument("--workers", type=int, default=0, help="parallel episode processes (default: one per core)")
    e.add_argument("--done", action="store_true",
                   help="with --conditions: episodes end on the policy's done head (method=chunk), success is the "
                        "sim's check at the end; reports the head's precision and recall")  # fmt: skip
    e.add_argument("--retries", type=int, default=0,
                   help="with --conditions: attempts after one that ends without done or success (step limit, "
                        "blocked, refused), from the same start, the scene left as it was")  # fmt: skip
    e.add_argument("--homes", default=None, metavar="A-B|H[,H...]|eval",
                   help="numbered homes (sim.homes) to evaluate in, 'eval' for the held-out sim.homes.EVAL_HOMES "
                        "(the zero-shot protocol): --episodes per home and condition (default 10, each start once), "
                        "resumable, per home and pooled, with 95 %% intervals")  # fmt: skip
    s = sub.add_parser("suite", help="every sim task family -> a results table in docs/results.md")
    _common(s, "runs/suite")
    s.add_argument("--tasks", nargs="+", default=None, help="subset of task families")
    s.add_argument("--results", type=Path, default=RESULTS)
    a = sub.add_parser(
        "ablate", help="one ablation: " + ", ".join(f"{k} ({v.description})" for k, v in ABLATIONS.items())
    )
    a.add_argument("name", choices=sorted(ABLATIONS))
    _common(a, "runs/ablate")
    a.add_argument("--results", type=Path, default=RESULTS)
    _conditions_args(a)
    c = sub.add_parser(
        "claims", help="the paper's claims as pairs of variants on the harder evaluation, with intervals"
    )
    _common(c, "runs/ablate")
    _conditions_args(c, default=HARDER_CELL)
    c.add_argument(
        "--only", nargs="+", default=None, metavar="CLAIM", help="a subset of: " + ", ".join(c.name for c in CLAIMS)
    )
    c.add_argument("--results", type=Path, default=RESULTS)
    h = sub.add_parser("honysim", help="a HoNY-sim corpus (many scenes x every task, never the evaluation home) "
                       "and an HPR encoder pretrained on it")  # fmt: skip
    h.add_argument("--out", type=Path, default=Path("runs/honysim"))
    h.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4], help="scene seeds (never 0; default 1-4)")
    h.add_argument("--tasks", nargs="+", default=None, help="task families (default: all)")
    h.add_argument("--demos", type=int, default=6, help="demonstrations per task and scene (default 6)")
    h.add_argument("--pretrain-epochs", type=int, default=2)
    h.add_argument("--size", default="640x480")
    h.add_argument("--no-shadows", action="store_true")
    hm = sub.add_parser("homes", help="record, convert and check one task in many numbered homes (sim.homes), "
                        "in parallel and resumable; never an evaluation home")  # fmt: skip
    hm.add_argument("--task", required=True, help="simulated task (see `sim-stick tasks`)")
    hm.add_argument("--homes", type=int, required=True, help="number of homes")
    hm.add_argument("--demos-per-home", type=int, required=True, help="demonstrations per home")
    hm.add_argument("--first-home", type=int, default=0, help="the first home's number (default 0)")
    hm.add_argument("--out", type=Path, default=None, help="corpus folder (default runs/homes/TASK)")
    hm.add_argument("--workers", type=int, default=0, help="parallel home processes (default: one per core)")
    hm.add_argument("--size", default="640x480", help="camera RGB size (default 640x480)")
    hm.add_argument("--no-shadows", action="store_true", help="render without shadows (faster)")
    z = sub.add_parser("zero-shot", help="policies taught in H numbered homes x D demos each, scored in held-out "
                       "homes they never saw: the homes-scaling curve, with intervals and what each point cost")  # fmt: skip
    z.add_argument("--task", required=True, help="simulated task (see `sim-stick tasks`)")
    z.add_argument("--points", nargs="+", default=["1x40", "5x8", "10x4", "20x2", "40x1"], metavar="HxD",
                   help="homes x demos per home (default: 40 demos over 1, 5, 10, 20 and 40 homes)")  # fmt: skip
    z.add_argument("--eval-homes", default="1000-1004", metavar="A-B|H[,H...]|eval",
                   help="held-out homes to score in (default 1000-1004; 'eval': all of sim.homes.EVAL_HOMES)")  # fmt: skip
    z.add_argument("--episodes", type=int, default=10, help="episodes per held-out home (default 10, each start once)")
    z.add_argument("--corpus", type=Path, default=None, help="the `dobbe homes` corpus (default runs/homes/TASK)")
    z.add_argument(
        "--out", type=Path, default=None, help="points' policies and evaluations (default runs/zero_shot/TASK)"
    )
    z.add_argument("--train", nargs="*", default=None, metavar="OVERRIDE",
                   help="policy-train overrides on the cpu config (default: augment=another_day)")  # fmt: skip
    z.add_argument("--workers", type=int, default=0, help="parallel processes (default: one per core)")
    z.add_argument("--results", type=Path, default=RESULTS, help="the results file to write the table into")
    z.add_argument("--size", default="640x480", help="camera RGB size, recorded and evaluated (default 640x480)")
    z.add_argument("--no-shadows", action="store_true", help="record without shadows (faster; evaluation keeps them)")
    args = p.parse_args(argv)

    if args.command == "homes":
        return _homes(args)
    if args.command == "zero-shot":
        return _zero_shot(args)
    if args.command == "demo":
        from dataclasses import replace

        from sim import conditions

        from .demo import run
        from .trials import EPISODES

        cells = tuple(c.label for c in conditions.parse(args.conditions)) if args.conditions else ()
        run(args.out, replace(_options(args), conditions=cells, episodes=args.episodes or EPISODES))
        return 0
    if args.command == "eval":
        return _eval(args)
    if args.command == "honysim":
        from sim import tasks

        from .honysim import run as honysim

        honysim(args.out, args.tasks or tasks.names(), args.seeds, args.demos, args.pretrain_epochs, args.size,
                not args.no_shadows)  # fmt: skip
        return 0
    if args.command == "claims":
        return _claims(args)
    from .experiments import ablate, append_results, rows_table, suite

    if args.command == "suite":
        rows = suite(args.out, _options(args), args.tasks)
        body = rows_table(rows, first="task")
        mean = sum(r["successes"] / r["starts"] for r in rows) / len(rows)
        body += f"\n\nAverage over the task families: **{100 * mean:.0f} %**."
        append_results(args.results, "Task suite (dobbe suite)", body)
    else:
        opts = _options(args)
        evaluation = _evaluation(args)
        t0 = time.perf_counter()
        rows = ablate(args.name, args.out, opts, evaluation)
        body = f"{ABLATIONS[args.name].description} on `{opts.task}`.\n\n" + rows_table(rows)
        if evaluation.cells:
            body += f"\n\n{_cells_note(evaluation)} Wall time {time.perf_counter() - t0:.0f} s."
        on_task = "" if opts.task == DemoOptions.task else f" ({opts.task})"  # one section per ablation and task
        on_cells = f" on {', '.join(evaluation.cells)}" if evaluation.cells else ""
        append_results(args.results, f"Ablation: {args.name}{on_task}{on_cells}", body)
    print(body)
    print(json.dumps(rows))
    return 0


def _zero_shot(args: argparse.Namespace) -> int:
    from .experiments import append_results
    from .scaling import ANOTHER_DAY, Point, scaling, scaling_table

    try:
        points = [Point.parse(t) for t in args.points]
        eval_homes = parse_homes(args.eval_homes)
        corpus = args.corpus or Path("runs/homes") / args.task
        out = args.out or Path("runs/zero_shot") / args.task
        out.mkdir(parents=True, exist_ok=True)
        overrides = ANOTHER_DAY if args.train is None else args.train
        t0 = time.perf_counter()
        rows = scaling(args.task, corpus, out, points, eval_homes, args.episodes, overrides, args.workers,
                       parse_size(args.size), not args.no_shadows)  # fmt: skip
    except ValueError as e:
        print(f"dobbe zero-shot: {e}", file=sys.stderr)
        return 2
    body = (f"`dobbe zero-shot --task {args.task}`: BC (`cpu` config, overrides "
            f"`{' '.join(overrides) or 'none'}`) taught in homes 0..H-1 "
            f"(H x D demonstrations), scored in held-out homes {args.eval_homes} ({args.episodes} episodes each, "
            "nominal). Intervals: Wilson over episodes, and a percentile bootstrap that resamples whole homes "
            "(episodes in one home are not independent). Record: worker seconds for the point's demonstrations; "
            "train and eval: wall seconds.\n\n" + scaling_table(rows)
            + f"\n\nWall time {time.perf_counter() - t0:.0f} s for this run (reused parts not counted).")  # fmt: skip
    append_results(args.results, f"Zero-shot in held-out homes: {args.task} (dobbe zero-shot)", body)
    print(body)
    print(json.dumps({"task": args.task, "rows": rows}))
    return 0


def _homes(args: argparse.Namespace) -> int:
    from .homes import describe, record_homes

    homes = list(range(args.first_home, args.first_home + args.homes))
    out = args.out or Path("runs/homes") / args.task
    try:
        summary = record_homes(out, args.task, homes, args.demos_per_home, parse_size(args.size),
                               not args.no_shadows, args.workers)  # fmt: skip
    except ValueError as e:
        print(f"dobbe homes: {e}", file=sys.stderr)
        return 2
    print(describe(summary))
    print(json.dumps(summary), flush=True)
    return 1 if summary["failed"] else 0


def _conditions_args(p: argparse.ArgumentParser, default: str | None = None) -> None:
    p.add_argument("--conditions", default=default, metavar="CELL[,CELL...]",
                   help="evaluate every variant on these 'another day' cells (sim.conditions) with intervals"
                        + (f" (default {default})" if default else " instead of the 10 nominal starts"))  # fmt: skip
    p.add_argument("--episodes", type=int, default=None, help="episodes per cell (default 50)")
    p.add_argument("--workers", type=int, default=0, help="parallel episode processes (default: one per core)")


def _evaluation(args: argparse.Namespace):
    from sim import conditions

    from .experiments import Evaluation
    from .trials import EPISODES

    cells = tuple(c.label for c in conditions.parse(args.conditions)) if args.conditions else ()
    return Evaluation(cells, args.episodes or EPISODES, args.workers)


def _cells_note(evaluation) -> str:
    from .trials import describe

    cells = "; ".join(f"`{c}`: {describe(c)}" for c in evaluation.cells)
    return (
        f"{evaluation.episodes} episodes per cell ({cells}); each cell k/n = rate [95 % Wilson interval]; "
        "beside a variant, `>`/`<` when its interval separates from the first row's, `~` when not told apart."
    )


def _claims(args: argparse.Namespace) -> int:
    from .claims import claims_table, lacks, run
    from .experiments import append_results, rows_table

    opts, evaluation = _options(args), _evaluation(args)
    t0 = time.perf_counter()
    rows, verdicts = run(args.out, opts, evaluation, args.only, args.encoder_weights)
    seconds = time.perf_counter() - t0
    body = (f"On `{opts.task}`, scene {opts.seed}, {opts.demos} demonstrations unless the variant says otherwise. "
            f"{_cells_note(evaluation)}\n\n" + claims_table(verdicts) + "\n\nThe variants:\n\n"
            + rows_table(list(rows.values())))  # fmt: skip
    notes = lacks(verdicts)
    if notes:
        body += "\n\nWhere a claim is not reproduced, what the simulator lacks:\n\n" + "\n".join(notes)
    body += f"\n\nWall time {seconds:.0f} s for what this run trained and evaluated (reused parts not counted)."
    append_results(args.results, "The paper's claims, measured (dobbe claims)", body)
    print(body)
    print(json.dumps({"claims": verdicts, "variants": rows, "wall_seconds": round(seconds, 1)}))
    return 0


def _eval(args: argparse.Namespace) -> int:
    if args.homes is None and args.seeds is None:
        from policy.provenance import recorded_homes

        if recorded_homes(args.checkpoint, args.task):
            print("dobbe eval: the policy was taught in numbered homes: evaluating zero-shot in the held-out ones "
                  "(--homes eval; --homes or --seeds picks others)", file=sys.stderr)  # fmt: skip
            args.homes = "eval"
    if args.homes is not None:
        return _eval_homes(args)
    if args.seeds is None:
        from policy.provenance import recorded_scene

        recorded = recorded_scene(args.checkpoint, args.task)
        args.seeds = [0 if recorded is None else recorded]
    if args.conditions is not None:
        return _eval_conditions(args)
    from .evaluation import evaluate, table

    episodes = evaluate(args.checkpoint, args.task, tuple(args.seeds), args.starts, args.out, rgb_size=parse_size(args.size),
                        backend=args.backend, depth_faults=args.depth_faults)  # fmt: skip
    print(table(episodes))
    successes = sum(e.result.success for e in episodes)
    summary = {"checkpoint": str(args.checkpoint), "task": args.task, "seeds": args.seeds, "starts": args.starts,
               "episodes": len(episodes), "successes": successes, "success_rate": successes / max(1, len(episodes))}  # fmt: skip
    if args.out is not None:
        from .evaluation import grasp_camera_position
        from .report import write_report

        grasp = grasp_camera_position(args.task, args.seeds[0])
        write_report(args.out / "report", {**summary, "starts": len(episodes), "evaluated_on": "simulated Stretch",
                                           "encoder": "see checkpoint"}, episodes, grasp, [])  # fmt: skip
    print(json.dumps(summary))
    return 0


def parse_homes(text: str) -> list[int]:
    """``1000-1004``, ``3,7,9`` or ``eval`` (every held-out home) as home numbers, each once, in order."""
    from sim.homes import EVAL_HOMES

    if text.strip() == "eval":
        return list(EVAL_HOMES)
    homes: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            span = range(int(lo), int(hi) + 1) if sep else [int(lo)]
        except ValueError:
            raise ValueError(f"--homes {text!r}: {part!r} is neither a home number nor a range A-B") from None
        homes += [h for h in span if h not in homes]
    if not homes or min(homes) < 0:
        raise ValueError(f"--homes {text!r}: need home numbers >= 0")
    return homes


def _eval_homes(args: argparse.Namespace) -> int:
    from policy.provenance import recorded_seen_homes, seen_among
    from sim import conditions

    from .trials import STARTS, evaluate_homes, homes_summary, homes_table

    try:
        homes = parse_homes(args.homes)
        cells = [c.label for c in conditions.parse(args.conditions or "nominal")]
    except ValueError as e:
        print(f"dobbe eval: {e}", file=sys.stderr)
        return 2
    for source, overlap in seen_among(recorded_seen_homes(args.checkpoint), homes).items():
        print(f"dobbe eval: note: home(s) {overlap} are among the policy's {source}' homes: not zero-shot there",
              file=sys.stderr)  # fmt: skip
    t0 = time.perf_counter()
    results = evaluate_homes(args.checkpoint, args.task, homes, cells, args.episodes or STARTS, args.out,
                             rgb_size=parse_size(args.size), backend=args.backend, workers=args.workers,
                             done=args.done, retries=args.retries)  # fmt: skip
    report = homes_summary(args.checkpoint, args.task, results, time.perf_counter() - t0)
    print(homes_table(report))
    print(json.dumps(report))
    return 0


def done_line(scores: dict) -> str:
    def share(v):
        return "n/a" if v is None else f"{100 * v:.0f} %"

    return (
        f"done ended {scores['done']} of {scores['episodes']} single-attempt episodes, precision "
        f"{share(scores['precision'])}, recall {share(scores['recall'])}; mean tries {scores['mean_tries']:.2f}"
    )


def _eval_conditions(args: argparse.Namespace) -> int:
    import time

    from sim import conditions

    from .trials import EPISODES, done_scores, evaluate_conditions, rates, rates_table, summary

    try:
        cells = [c.label for c in conditions.parse(args.conditions)]
    except ValueError as e:
        print(f"dobbe eval: {e}", file=sys.stderr)
        return 2
    if len(args.seeds) > 1:
        print("dobbe eval: --conditions evaluates in one home (the demonstrations'); pass one --seeds", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    results = evaluate_conditions(args.checkpoint, args.task, cells, seed=args.seeds[0], episodes=args.episodes or EPISODES,
                                  out=args.out, rgb_size=parse_size(args.size), backend=args.backend,
                                  workers=args.workers, done=args.done, retries=args.retries)  # fmt: skip
    per_cell = rates(results)
    print(rates_table(per_cell))
    report = summary(args.checkpoint, args.task, args.seeds[0], per_cell, time.perf_counter() - t0)
    if args.done or args.retries:
        report["done"] = {cell: done_scores(rs) for cell, rs in results.items()}
        for cell, scores in report["done"].items():
            print(f"{cell}: {done_line(scores)}")
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
