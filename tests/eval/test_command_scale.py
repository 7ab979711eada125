"""``benchmarks/command_scale.py``: a policy's commands scaled on the evaluation tasks."""

from __future__ import annotations

import csv
import importlib.util
import inspect
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from compass.eval.cells import eval_scene_job
from compass.policies.closed_loop import policy_setup
from compass.presets import get_preset

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "command_scale.py"


def scale(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=300, check=False
    )


def _trials(path: Path, scene: str) -> list[tuple[str, str, str]]:
    with path.open(newline="") as f:
        return [
            (r["trial"], r["success"], r["travel_time"]) for r in csv.DictReader(f) if r["scene"] == scene
        ]


def test_factor_one_gives_the_cells_trials(tiny_specialist_run, tmp_path):
    cfg = get_preset("quick")
    scene = cfg.eval.scenes[0]
    out = tmp_path / "same.json"
    run = scale(str(tiny_specialist_run), "--robot", "h1", "--preset", "quick", "--trials", "2",
                "--threads", "1", "--out", str(out))  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    camera = policy_setup(str(tiny_specialist_run))[2]
    job = eval_scene_job(cfg.eval, camera, tiny_specialist_run, "h1", scene, None, 2)
    own = [(str(r["trial"]), str(r["success"]), str(r["travel_time"])) for r in job["records"]]
    assert own == _trials(out.with_suffix(".csv"), scene)


def _module():
    spec = importlib.util.spec_from_file_location("command_scale", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class _Batch:
    def __init__(self):
        self.reset_mask = None

    def reset(self, mask):
        self.reset_mask = mask

    def act(self, obs, ids=None):
        n = 4 if ids is None else len(ids)
        return torch.ones(n, 3)


class _Whole:
    def reset(self, mask):
        pass

    def act(self, obs):
        return torch.full((4, 3), 2.0)


def test_the_scaled_policy_scales_each_axis_and_keeps_the_act_signature():
    scaled_policy = _module().ScaledPolicy
    scale = torch.tensor([0.5, 1.0, 0.25])
    inner = _Batch()
    policy = scaled_policy(inner, scale)
    assert torch.equal(policy.act({}, ids=torch.tensor([0, 2])), torch.tensor([[0.5, 1.0, 0.25]] * 2))
    policy.reset(torch.tensor([True]))
    assert inner.reset_mask is not None
    whole = scaled_policy(_Whole(), scale)
    assert "ids" not in inspect.signature(whole.act).parameters  # evaluation then steps every env
    assert torch.equal(whole.act({}), torch.tensor([[1.0, 2.0, 0.5]] * 4))


def test_a_factor_outside_its_range_is_refused_in_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["command_scale.py", "follower", "--robot", "h1", "--wz", "0",
                                      "--out", str(tmp_path / "x.json")])  # fmt: skip
    with pytest.raises(SystemExit) as exit_:
        _module().main()
    assert exit_.value.code == 2
    assert "--wz: a factor in (0, 2], got 0.0" in capsys.readouterr().err.strip().splitlines()[-1]
    assert not (tmp_path / "x.json").exists()
