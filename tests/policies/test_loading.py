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
