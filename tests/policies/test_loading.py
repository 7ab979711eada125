"""``compass.policies.loading``: one entry that builds any run folder's policy from its metadata."""

from __future__ import annotations

import torch
from safetensors.torch import load_file

import compass.sim.env
from compass.policies.loading import load
from compass.policies.runs import latest_checkpoint


def test_load_builds_every_kind_from_its_metadata_without_a_simulator(tiny_runs, monkeypatch):
    """``compass.policies.loading.load``: one entry for every kind; a specialist needs no env."""

    def no_simulator(*args, **kwargs):
        raise AssertionError("loading a policy built a simulator")

    monkeypatch.setattr(compass.sim.env.NavVecEnv, "__init__", no_simulator)
    base, spec, gen = load(tiny_runs["base"]), load(tiny_runs["specialist"]), load(tiny_runs["generalist"])
    assert (base.kind, base.name) == ("base", "base")
    assert (spec.kind, spec.name) == ("residual", "specialist") and spec.specialist is not None
    assert spec.specialist.cfg.embodiment == "h1" and spec.specialist.cfg.residual
    assert (gen.kind, gen.name) == ("generalist", "generalist-physical") and gen.generalist is not None
    assert gen.generalist.trained == ["h1"]
    # the actor holds exactly the actor's half of the specialist's stored weights
    weights = load_file(str(latest_checkpoint(tiny_runs["specialist"]) / "model.safetensors"))
    actor = spec.specialist.actor.state_dict()
    assert actor and all(torch.equal(v, weights[f"actor.{k}"]) for k, v in actor.items())


def test_a_run_loads_from_its_spec_alone_and_an_older_run_from_its_config(tiny_runs, tmp_path):
    """The trainers write a small ``spec``; loading needs no training config (older runs: only it)."""
    import json
    import shutil

    for kind, run in tiny_runs.items():
        ref = load(run)
        for drop in ("config", "spec"):  # spec alone; a run written before specs
            copy = tmp_path / f"{kind}-{drop}"
            shutil.copytree(run, copy)
            meta_file = latest_checkpoint(copy) / "meta.json"
            meta = json.loads(meta_file.read_text())
            assert "spec" in meta and "config" in meta, kind  # what the trainers write
            del meta[drop]
            meta_file.write_text(json.dumps(meta))
            got = load(copy)
            assert (got.kind, got.name) == (ref.kind, ref.name)
            assert got.base.cfg == ref.base.cfg
            if ref.specialist is not None:
                assert got.specialist is not None and got.specialist.cfg == ref.specialist.cfg
            if ref.generalist is not None:
                assert got.generalist is not None and got.generalist.cfg == ref.generalist.cfg
                state, want = got.generalist.model.state_dict(), ref.generalist.model.state_dict()
                assert all(torch.equal(state[k], v) for k, v in want.items())
