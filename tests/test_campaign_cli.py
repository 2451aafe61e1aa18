"""``lurempc campaign``: the command runs a campaign on its own cluster, refuses what it must."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import lurempc.examples
from lurempc.cli import main
from lurempc.cli._campaign import parse_runs

ARM = str(Path(lurempc.examples.__file__).parent / "arm.toml")
"""The shipped plant file of the robot arm (what ``lurempc examples arm`` writes)."""


def run_cli(*args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "lurempc", "campaign", *args], capture_output=True, text=True, timeout=timeout
    )


def test_a_small_campaign_runs_end_to_end(tmp_path, capsys):
    out = tmp_path / "c"
    args = [ARM, "--controllers", "linear", "--runs", "3", "--t-final", "0.3", "--families", "tanh,upper_edge"]
    done = run_cli(*args, "--workers", "1", "--out", str(out), "--json", "--no-progress")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["campaign"]["total_runs"] == 3 and summary["controllers"]["linear"]["ok"] == 3
    assert summary["timing"]["workers"] == 1
    assert {"campaign.json", "design-linear.json", "part-00000.parquet", "summary.json", "report.md"} <= {
        p.name for p in out.iterdir()
    }
    assert f"lurempc campaign {ARM} --controllers linear --runs 3" in (out / "report.md").read_text()
    assert main(["campaign", *args, "--seed", "5", "--resume", "--out", str(out)]) == 1  # other settings
    assert "other settings (seed differ)" in capsys.readouterr().err


def test_an_existing_campaign_needs_resume(tmp_path, capsys):
    out = tmp_path / "c"
    out.mkdir()
    (out / "mine.txt").write_text("not lurempc's")
    assert main(["campaign", ARM, "--out", str(out), "--runs", "2", "--no-progress"]) == 1
    assert "lurempc did not create" in capsys.readouterr().err


def test_a_missing_plant_file_is_one_line(tmp_path, capsys):
    assert main(["campaign", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "c"), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nope.toml" in err and "No such file" in err  # as lurempc simulate says it


@pytest.mark.parametrize(
    "argv",
    [
        ["--controllers", "linear,pid"],
        ["--runs", "robust=x"],
        ["--runs", "0"],
        ["--jitter", "0.5"],
        ["--starts", "corners"],
        ["--engine", "euler"],
    ],
)
def test_usage_errors_exit_2(argv, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["campaign", ARM, "--out", str(tmp_path / "c"), *argv])
    assert exc.value.code == 2


def test_runs_per_controller():
    assert parse_runs("linear=5000,offline=5000,robust=2000") == {"linear": 5000, "offline": 5000, "robust": 2000}
    assert parse_runs("40") == 40
