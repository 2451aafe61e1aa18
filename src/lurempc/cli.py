"""The ``lurempc`` command line."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from . import __version__
from .errors import LurempcError

__all__ = ["main"]

FORMATS = ("png", "svg", "pdf")


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lurempc",
        description="Robust control and MPC of constrained, sector-bounded Lur'e systems.",
    )
    parser.add_argument("--version", action="version", version=f"lurempc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser(
        "reproduce",
        help="run the paper's robot-arm study (Sec. 8): designs, four controllers, figures, report",
        description=(
            "Runs the four controllers of the paper on the flexible-link robot arm from "
            "x0 = [1.1, 0, 0, 0] for 2.5 s and writes figures, summary.json and report.md."
        ),
    )
    rep.add_argument("--out", type=Path, default=Path("lurempc-results"),
                     help="output folder (default: ./lurempc-results)")
    rep.add_argument("--quick", action="store_true",
                     help="a CI-sized run: shorter horizon, fewer ellipsoids and robustness cases")
    rep.add_argument("--a43", type=_finite_float, default=-16.7,
                     help="the entry A[3,2] of the arm (default -16.7 as printed; -16.17 splits -3.33 sin x3 exactly)")
    rep.add_argument("--format", choices=FORMATS, default="png", help="figure format (default png)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``lurempc`` console script; returns the exit status."""
    args = _parser().parse_args(argv)
    if args.command == "reproduce":
        from .reproduce import ReproduceSettings, run_cli

        if args.out.exists() and not args.out.is_dir():
            print(f"lurempc: error: --out {args.out} exists and is not a folder", file=sys.stderr)
            return 1
        try:
            return run_cli(ReproduceSettings(out=args.out, quick=args.quick, a43=args.a43, fmt=args.format))
        except (LurempcError, OSError) as exc:
            print(f"lurempc: error: {type(exc).__name__}: {exc}", file=sys.stderr)
            return 1
    return 2  # pragma: no cover - argparse enforces a command


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
