"""The nominal evaluation starts of a checkpoint rendered with and without shadows, nothing else changed.

    .venv/bin/python scripts/shadowless.py CHECKPOINT [--task drawer_open] [--episodes 10]

The "another day" lighting turns shadows off on 30 % of its days, and a policy taught only with shadows can
read them as cues; this isolates that one change from the rest of the day (sun, lamp colour, ambient). Each
episode is the robot server's loop on the simulated Stretch, as ``dobbe eval`` runs it (one process).
"""

from __future__ import annotations

import argparse
import sys


def run(checkpoint: str, task: str, episodes: int, shadows: bool) -> list[dict]:
    import sim  # noqa: F401  (first: chooses MuJoCo's GL backend)
    from dobbe import trials
    from robot_server.runner import run_one
    from sim import conditions

    acting, kinematics = trials._shared(checkpoint, "auto")
    results = []
    for i in range(episodes):
        env = conditions.episode_env(task, 0, [], [0, i])
        env.camera.shadows = shadows
        session = trials.sim_session(env, acting, kinematics, task)
        try:
            results.append(run_one(session, i % trials.STARTS, i).summary())
        finally:
            session.close()
    return results


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--task", default="drawer_open")
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args(argv)
    for shadows in (True, False):
        results = run(args.checkpoint, args.task, args.episodes, shadows)
        reasons = sorted({r["end_reason"] for r in results if not r["success"]})
        print(f"shadows {'on ' if shadows else 'off'}: {sum(r['success'] for r in results)}/{len(results)}"
              + (f" (failures: {', '.join(reasons)})" if reasons else ""), flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
