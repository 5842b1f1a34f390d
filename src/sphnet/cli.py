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


# Each entry adds one sub-command; commands register here and nowhere else.
_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [_add_demo]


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
