"""The command reference, generated from ``lurempc.cli.build_parser()`` at build time.

A MkDocs hook (``hooks:`` in mkdocs.yml): on every page, the line ``<!-- cli-reference -->``
is replaced by the Markdown of the parser and all its subcommands, walked recursively, so a
subcommand registered in ``lurempc.cli.SUBCOMMANDS`` appears on the site without an edit
here. The package is imported from this tree's ``src/`` (not an installed copy), so the
page describes the code it is built with. :func:`reference` is also what tests/test_docs.py
checks.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

MARKER = "<!-- cli-reference -->"
WIDTH = 100
"""Columns of the usage lines (argparse reads $COLUMNS; fixed here so the page does not depend on the terminal)."""
SRC = Path(__file__).resolve().parents[2] / "src"


@contextlib.contextmanager
def _columns(width: int) -> Iterator[None]:
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(width)
    try:
        yield
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old


def _subcommands(parser: argparse.ArgumentParser) -> list[tuple[str, str, argparse.ArgumentParser]]:
    """(name, one-line help, parser) of each subcommand, in registration order, aliases once."""
    found: list[tuple[str, str, argparse.ArgumentParser]] = []
    for action in parser._actions:  # argparse has no public walk of its subparsers
        if isinstance(action, argparse._SubParsersAction):
            helps = {choice.dest: choice.help or "" for choice in action._choices_actions}
            seen: set[int] = set()
            for name, sub in action.choices.items():
                if id(sub) not in seen:
                    seen.add(id(sub))
                    found.append((name, helps.get(name, ""), sub))
    return found


def _cell(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


def _option_rows(parser: argparse.ArgumentParser) -> list[str]:
    rows = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction | argparse._HelpAction):
            continue
        if action.option_strings:
            names = ", ".join(f"`{s}`" for s in action.option_strings)
            if action.nargs != 0:
                names += f" `{action.metavar or action.dest.upper()}`"
        else:
            names = f"`{action.metavar or action.dest}`"
        default = action.default
        shown = "" if default in (None, False, argparse.SUPPRESS) or action.nargs == 0 else f"`{default}`"
        choices = "" if action.choices is None else " (one of " + ", ".join(f"`{c}`" for c in action.choices) + ")"
        rows.append(f"| {names} | {shown} | {_cell((action.help or '') % _help_vars(action))}{choices} |")
    return rows


def _help_vars(action: argparse.Action) -> dict[str, Any]:
    """What argparse substitutes in a help string (``%(default)s`` ...)."""
    return {**vars(action), "prog": "lurempc"}


def _section(name: str, summary: str, parser: argparse.ArgumentParser, level: int) -> list[str]:
    anchor = name.replace(" ", "-")
    lines = [f"{'#' * level} `{name}` {{ #{anchor} }}", ""]
    text = parser.description or summary
    if text:
        lines += [_cell(text), ""]
    with _columns(WIDTH):
        usage = parser.format_usage().strip()
    lines += ["```text", usage, "```", ""]
    rows = _option_rows(parser)
    if rows:
        lines += ["| argument | default | meaning |", "|---|---|---|", *rows, ""]
    subs = _subcommands(parser)
    if subs:
        lines += ["| command | what it does |", "|---|---|"]
        lines += [f"| [`{name} {sub}`](#{anchor}-{sub}) | {_cell(help_)} |" for sub, help_, _ in subs]
        lines.append("")
        for sub, help_, child in subs:
            lines += _section(f"{name} {sub}", help_, child, min(level + 1, 6))
    if parser.epilog:
        lines += [_cell(parser.epilog), ""]
    return lines


def reference(parser: argparse.ArgumentParser | None = None, level: int = 2) -> str:
    """The Markdown reference of ``parser`` (default: ``lurempc.cli.build_parser()``)."""
    if parser is None:
        if str(SRC) not in sys.path:
            sys.path.insert(0, str(SRC))
        from lurempc.cli import build_parser

        parser = build_parser()
    return "\n".join(_section(parser.prog, "", parser, level))


def on_page_markdown(markdown: str, **kwargs: Any) -> str:
    """MkDocs hook: expand the marker where a page has it."""
    if MARKER not in markdown:
        return markdown
    return markdown.replace(MARKER, reference())
