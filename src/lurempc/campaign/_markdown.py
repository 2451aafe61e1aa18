"""The Markdown report of a campaign (``report.md``) from its summary (internal)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ._members import FAMILY_LABELS

__all__ = ["report_markdown", "summary_table"]


def _fmt(v: Any, spec: str = ".4f") -> str:
    return "–" if v is None else format(v, spec)


def _row(name: str, s: Mapping[str, Any]) -> str:
    worst = s["worst_constraint"]
    w = "–" if worst is None else f"{worst['value']:.4f} (run {worst['run']}, row {worst['row']})"
    J = s["J_final"]
    return (
        f"| {name} | {s['runs']} | {s['violations']} | {_fmt(s['exits'], 'd')} | "
        f"{_fmt(s['lyapunov_increases'], 'd')} | {w} | {_fmt(J['median'])} | {_fmt(J['p95'])} | {_fmt(J['max'])} | "
        f"{s['fallbacks']} | {_fmt(s['uncertified_steps'], 'd')} | {s['errors'] + s['nan']} |"
    )


HEADER = (
    "| {what} | runs | violations | exits | Lyapunov increases | worst constraint | J median | J p95 | J max "
    "| fallbacks | uncertified steps | errors |\n|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def summary_table(summary: Mapping[str, Any]) -> list[str]:
    """The table of one line per controller (Markdown lines)."""
    return [HEADER.format(what="controller"), *(_row(s["label"], s) for s in summary["controllers"].values())]


def _intro(summary: Mapping[str, Any], command: str | None) -> list[str]:
    """What ran: runs, length, seed, engine, starts, nonlinearities, jitter, and the command."""
    camp = summary["campaign"]
    where = (
        "in continuous time (simulate_batch's interpolant of each step)"
        if camp["engine"] == "batch"
        else f"on a grid of at most {camp['max_step']:g} s"
    )
    lines = [
        f"# Robustness campaign on the plant `{camp['plant']}`",
        "",
        f"{camp['total_runs']} closed loops of {camp['t_final']:g} s (seed {camp['seed']}, engine "
        f"`{camp['engine']}`, constraints evaluated {where} and at every controller call). Initial states: "
        + ", ".join(camp["starts"])
        + " (in each controller's certified "
        "ellipsoid); true nonlinearities: "
        + ", ".join(FAMILY_LABELS.get(f, f) for f in camp["families"])
        + "."
        + (f" Sampling jitter of the robust NMPC: ±{camp['jitter']:g} of its period." if camp["jitter"] else ""),
        "",
    ]
    if command:
        lines += ["Produced by", "", "```bash", command, "```", ""]
    return lines


def _verdict(summary: Mapping[str, Any]) -> list[str]:
    """The certified schemes' verdict with the tolerances that define it, and the QIH caveat."""
    tol, clean, lines = summary["tolerances"], summary["certified_clean"], []
    if clean is not None:
        verdict = "hold" if clean else "do **not** hold"
        lines += [
            f"**Certified schemes (Theorem 1, Algorithms 1-2, Theorem 3): the guarantees {verdict} in every run** "
            f"(a violation is a row value above 1 + {tol['violation']:g}, an exit a level x'Px/alpha above "
            f"1 + {tol['exit']:g}, a Lyapunov increase a rise of x'Px/alpha within one segment above "
            f"{tol['lyapunov_rtol']:g} times the level + {tol['lyapunov_atol']:g}).",
            "",
        ]
    lines += [*summary_table(summary), ""]
    if "qih" in summary["controllers"]:
        lines += [
            "The QIH-NMPC predicts with the nominal model and has no guarantee for another member of the "
            "sector: its violations under model mismatch are expected and reported as measured. Its exits and "
            "Lyapunov increases are not defined (no certificate in force).",
            "",
        ]
    return lines


def _details(summary: Mapping[str, Any], figures: Mapping[str, str]) -> list[str]:
    """One table per controller by nonlinearity, the figures, and the failed runs."""
    lines: list[str] = []
    for s in summary["controllers"].values():
        lines += [f"## {s['label']}", "", HEADER.format(what="true nonlinearity")]
        lines += [_row(FAMILY_LABELS.get(fam, fam), fs) for fam, fs in s["families"].items()]
        lines.append("")
    for key, title in (
        ("worst_constraint", "Worst constraint value per run"),
        ("cost", "Cost J(T) per nonlinearity"),
        ("worst_runs", "The five worst runs, replayed"),
    ):
        if key in figures:
            lines += [f"## {title}", "", f"![{title}]({figures[key]})", ""]
    if summary["failed_runs"]:
        lines += [
            "## Failed runs",
            "",
            "| run | controller | nonlinearity | outcome | error |",
            "|---|---|---|---|---|",
        ]
        for r in summary["failed_runs"]:
            msg = str(r["error"]).replace("|", "\\|")[:300]
            lines.append(
                f"| {r['run']} | {r['controller']} | {r['family']} | {r['outcome']} | {r['error_type']}: {msg} |"
            )
        lines.append("")
    return lines


def report_markdown(summary: Mapping[str, Any], figures: Mapping[str, str], command: str | None = None) -> str:
    """The report: what ran, the verdict for the certified schemes, one table per controller, the figures."""
    lines = _intro(summary, command or summary["campaign"].get("command"))
    lines += _verdict(summary) + _details(summary, figures)
    t = summary["timing"]
    calls = t["calls"]
    lines += [
        f"Wall time of the closed loops: {t['total_wall_time_s']:.0f} s in {len(calls)} call(s) "
        f"({_fmt(t['total_runs_per_second'], '.2f')} runs/s"
        + (f" on {calls[-1]['workers']} workers" if calls else "")
        + f"); {t['run_seconds_total']:.0f} s of runs in all. Every run's record is in `part-*.parquet`.",
        "",
    ]
    return "\n".join(lines)
