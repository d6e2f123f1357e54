"""``robot-server``: ``run`` (the control loop, Hydra: ``configs/robot/default.yaml``), ``serve-policy``
(remote inference on a GPU computer), ``urdf`` (the Stretch-with-iPhone URDF the IK uses), ``plan`` (the
joint motion one action would command, ``robot_server.plan``) and ``calibrate-mount`` (measure the phone's
pose on the wrist, ``robot_server.calibrate_mount``)."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from hardware.design import MOUNT_VARIANTS


def run_loop(overrides: list[str]) -> int:
    import hydra
    from omegaconf import OmegaConf

    from configs import config_dir

    from .interfaces import CameraLost, HardwareMissing, RobotStopped
    from .runner import run

    @hydra.main(config_path=str(config_dir("robot")), config_name="default", version_base=None)
    def _app(cfg) -> None:
        try:
            run(OmegaConf.to_container(cfg, resolve=True))
        except (
            RobotStopped,
            CameraLost,
            HardwareMissing,
            ValueError,
        ) as e:  # a no from the robot, the phone or the config: one line
            print(f"robot-server: {e}", file=sys.stderr)
            raise SystemExit(2) from None

    sys.argv = ["robot-server run", *overrides]
    _app()
    return 0


def run_urdf(args: argparse.Namespace) -> int:
    from hardware.stretch.urdf import write_urdf

    path = write_urdf(args.out, robot=args.robot_model)
    print(f"{path}: {args.robot_model} with the base-x joint and the iPhone camera link at its mount variant")
    return 0


def run_serve(args: argparse.Namespace) -> int:
    import torch

    import policy

    from .remote import TOKEN_ENV, PolicyServer

    token = Path(args.token_file).read_text().strip() if args.token_file else os.environ.get(TOKEN_ENV)
    torch.set_num_threads(args.threads)
    acting = policy.load(args.policy, device=args.device)
    server = PolicyServer(acting, token, host=args.host, port=args.port).start()
    host, port = server.address
    print(json.dumps({"serving": args.policy, "host": host, "port": port}), flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "run":  # Hydra owns the rest of the command line
        return run_loop(argv[1:])
    p = argparse.ArgumentParser(prog="robot-server", description="Run trained policies on the Stretch.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sub.add_parser("run", help="run a policy on the robot: robot-server run policy=CKPT robot=sim task=T episodes=N "
                   "(Hydra overrides, configs/robot/default.yaml)")  # fmt: skip
    s = sub.add_parser("serve-policy", help="serve a policy to a remote robot-server (token from $DOBBE_POLICY_TOKEN)",
                       description="Serve policy.act over TCP to robot-server run remote.host=... . The shared "
                       "token comes from $DOBBE_POLICY_TOKEN or --token-file, never the command line.")  # fmt: skip
    s.add_argument("--policy", required=True, help="policy-train checkpoint")
    s.add_argument("--host", default="127.0.0.1", help="interface to listen on (default: localhost only)")
    s.add_argument("--port", type=int, default=5555)
    s.add_argument("--token-file", help="file holding the shared token (else $DOBBE_POLICY_TOKEN)")
    s.add_argument("--device", default="cuda" if _cuda() else "cpu")
    s.add_argument("--threads", type=int, default=2)
    s.set_defaults(handler=run_serve)
    u = sub.add_parser("urdf", help="write the Stretch-with-iPhone URDF the IK uses",
                       description="Write the Stretch URDF with the virtual base-x joint and the iPhone camera "
                       "link at the robot model's mount variant (hardware.MOUNTS).")  # fmt: skip
    u.add_argument("--out", type=Path, required=True, help="URDF file to write")
    u.add_argument(
        "--robot-model",
        default="stretch3",
        choices=sorted(MOUNT_VARIANTS),
        help="stretch3 (SE3, SG3 + D405) | stretch2 (RE2, Dex Wrist and standard gripper)",
    )
    u.set_defaults(handler=run_urdf)
    from .calibrate_mount import add_parser as add_calibrate_mount
    from .plan import add_parser as add_plan

    add_plan(sub)
    add_calibrate_mount(sub)
    args = p.parse_args(argv)
    return int(args.handler(args) or 0)


def _cuda() -> bool:
    try:
        import torch

        return torch.cuda.is_available()
    except ImportError:
        return False


if __name__ == "__main__":
    sys.exit(main())
