"""A kill at any moment loses at most the episode in flight: the fault-injection harness, reduced.

``benchmarks/kill_writers.py`` SIGKILLs writers at random moments and checks what each kill
left, that a resume completes, and that no committed episode was lost or duplicated. Here it
runs on the demonstration recorder and the LeRobot export (two kill chains each); the full
form covers every writer with 200+ kills.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "kill_writers.py"


def test_killed_writers_leave_readable_outputs_that_resume(tmp_path: Path) -> None:
    run = subprocess.run(
        [
            sys.executable,
            str(SCRIPT),
            "--kills",
            "8",
            "--writers",
            "demos,lerobot",
            "--chain",
            "2",
            "--seed",
            "1",
            "--workdir",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    report = json.loads(run.stdout)
    assert report["kills"] == 8
    assert report["writers"]["demos"]["kills"] == 4 and report["writers"]["lerobot"]["kills"] == 4
    for key in ("unreadable_outputs", "failed_resumes", "episodes_lost", "episodes_duplicated"):
        assert report[key] == 0, (key, report["writers"])
