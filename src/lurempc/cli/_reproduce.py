"""``lurempc reproduce``: the paper's robot-arm study (Sec. 8)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ._common import add_common_options, finite_float, folder, guarded

__all__ = ["register", "FORMATS"]

FORMATS = ("png", "svg", "pdf")


def register(sub: Any) -> None:
    """Add the ``reproduce`` subcommand."""
    rep = sub.add_parser(
        "reproduce",
        help="run the paper's robot-arm study (Sec. 8): designs, four controllers, figures, report",
        description=(
            "Runs the four controllers of the paper on the flexible-link robot arm from "
            "x0 = [1.1, 0, 0, 0] for 2.5 s and writes figures, summary.json and report.md."
        ),
    )
    rep.add_argument(
        "--out", type=folder, default=Path("lurempc-results"), help="output folder (default: ./lurempc-results)"
    )
    rep.add_argument(
        "--quick", action="store_true", help="a CI-sized run: shorter horizon, fewer ellipsoids and robustness cases"
    )
    rep.add_argument(
        "--a43",
        type=finite_float,
        default=-16.7,
        help="the entry A[3,2] of the arm (default -16.7 as printed; -16.17 splits -3.33 sin x3 exactly)",
    )
    rep.add_argument("--format", choices=FORMATS, default="png", help="figure format (default png)")
    add_common_options(rep)
    rep.set_defaults(run=guarded(_run))


def _run(args: argparse.Namespace) -> int:
    from ..reproduce import ReproduceSettings, run_cli

    settings = ReproduceSettings(out=args.out, quick=args.quick, a43=args.a43, fmt=args.format, force=args.force)
    return run_cli(settings, as_json=args.json)
