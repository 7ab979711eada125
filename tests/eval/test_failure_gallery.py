"""``benchmarks/failure_gallery.py``: the references draw as a run folder does; bad filters are refused."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "failure_gallery.py"


def gallery(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=300, check=False
    )


def test_the_follower_fails_in_the_office_and_is_drawn(tmp_path):
    out = tmp_path / "follower.png"
    run = gallery(
        "--policy", "follower", "--embodiment", "h1", "--scene", "office", "--preset", "quick",
        "--failures", "1", "--num-envs", "8", "--max-steps", "1500", "--out", str(out),
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    report = json.loads(run.stdout.strip().splitlines()[-1])
    assert report["policy"] == "follower"
    assert report["collision_check"] is True  # the benchmark's default task
    assert report["shown"] == 1 and report["episodes"] >= 1
    failed = sum(report["shown_outcomes"].values())
    assert failed == 1 and sum(report["causes"].values()) >= 1  # every failure has a cause
    assert out.is_file() and out.stat().st_size > 10_000


def test_an_unknown_cause_is_refused_in_one_line(tmp_path):
    run = gallery(
        "--policy", "follower", "--embodiment", "h1", "--cause", "bumped", "--out", str(tmp_path / "x.png")
    )
    assert run.returncode == 2
    assert "unknown cause 'bumped'" in run.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "x.png").exists()


def test_an_unknown_policy_is_refused_in_one_line(tmp_path):
    run = gallery(
        "--policy", str(tmp_path / "nothing"), "--embodiment", "h1", "--out", str(tmp_path / "x.png")
    )
    assert run.returncode == 2
    assert "--policy:" in run.stderr and "no checkpoint found" in run.stderr.strip().splitlines()[-1]
    assert "Traceback" not in run.stderr
