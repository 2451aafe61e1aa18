"""The commands of the README's "Your plant in five commands" run as written, in a new folder."""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import lurempc as lm

README = Path(__file__).resolve().parents[1] / "README.md"
SECTION = "## Your plant in five commands"
SOURCE = Path(lm.__file__).resolve().parents[1]
"""The folder the tested lurempc is imported from (the commands import the same one)."""


def commands() -> list[list[str]]:
    """The command lines of the section's bash blocks (comments removed)."""
    text = README.read_text(encoding="utf-8")
    body = text.split(SECTION, 1)[1].split("\n## ", 1)[0]
    lines = [ln for block in re.findall(r"```bash\n(.*?)```", body, flags=re.S) for ln in block.splitlines()]
    return [shlex.split(ln, comments=True) for ln in lines if shlex.split(ln, comments=True)]


def test_the_section_has_five_lurempc_commands():
    found = commands()
    assert len(found) == 5 and all(c[0] == "lurempc" for c in found)


def test_the_five_commands_run_in_a_new_folder(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(SOURCE), os.environ.get("PYTHONPATH", "")]))
    for command in commands():
        done = subprocess.run(
            [sys.executable, "-m", "lurempc", *command[1:]],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=900,
        )
        assert done.returncode == 0, f"{shlex.join(command)}:\n{done.stderr}"
    assert {"table.json", "table.h", "table.c", "summary.json"} <= {p.name for p in (tmp_path / "design").iterdir()}
    attacked = json.loads((tmp_path / "attacked" / "summary.json").read_text())
    assert attacked["nonlinearity"]["kind"] == "worst_case" and attacked["worst_constraint"] <= 1.0
    header = (tmp_path / "run" / "trajectory.csv").read_text().splitlines()[0]
    assert header == "time,segment,x1,x2,x3,x4,u1,J,table_index,fallback"
