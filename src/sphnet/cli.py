"""Command-line interface: ``sphnet COMMAND ...``.

This module only parses arguments and prints; every command calls a library function. Errors caused
by the user (:class:`sphnet.errors.SphnetError`) are printed as one line on stderr, exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from sphnet.errors import SphnetError

Command = Callable[[argparse.Namespace], int]


def _cmd_demo(args: argparse.Namespace) -> int:
    from sphnet.harmonics.demo import run_demo

    run_demo(bandwidths=args.bandwidths, print_fn=print)
    return 0


def _add_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the built-in demonstration")
    p.add_argument("--bandwidths", type=int, nargs="+", default=[8, 16, 32, 50],
                   help="bandwidths of the transform demo (default: 8 16 32 50)")
    p.set_defaults(func=_cmd_demo)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from sphnet.data.simulate.writer import simulate_dataset

    seqs = simulate_dataset(args.out, args.sensor, scene=args.scene, scans=args.scans, seed=args.seed,
                            height=args.height, x=args.x, y=args.y, roll_deg=args.roll_deg,
                            pitch_deg=args.pitch_deg, yaw_deg=args.yaw_deg, ego_speed=args.ego_speed,
                            progress=not args.quiet)
    for seq in seqs:
        print(seq)
    return 0


def _add_simulate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="simulate labelled LiDAR scans into a SemanticKITTI-layout dataset")
    p.add_argument("--sensor", action="append", required=True,
                   help="sensor profile name or .yaml path; repeat or comma-separate for several "
                        "(one sequence each)")
    p.add_argument("--scene", default="urban", help="scene kind: urban or offroad (default: urban)")
    p.add_argument("--scans", type=int, default=10, help="scans per sequence (default: 10)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default: 0)")
    p.add_argument("--out", required=True, help="dataset root; writes OUT/sequences/NN/...")
    p.add_argument("--height", type=float, default=None, help="mount height in m (default: the profile's)")
    p.add_argument("--x", type=float, default=0.0, help="mount x in m (default: 0)")
    p.add_argument("--y", type=float, default=0.0, help="mount y in m (default: 0)")
    p.add_argument("--roll-deg", type=float, default=0.0, help="mount roll in degrees (default: 0)")
    p.add_argument("--pitch-deg", type=float, default=0.0, help="mount pitch in degrees (default: 0)")
    p.add_argument("--yaw-deg", type=float, default=0.0, help="mount yaw in degrees (default: 0)")
    p.add_argument("--ego-speed", type=float, default=0.0,
                   help="vehicle speed during a sweep, m/s (default: 0)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_simulate)


# Each entry adds one sub-command; commands register here and nowhere else.
_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [_add_demo, _add_simulate]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sphnet", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except SphnetError as err:
        print(f"sphnet {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"sphnet {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
