"""``compass.sim.bodies``: random robot bodies and the physical features' fixed normalisation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from compass.sim.bodies import (
    BODY_RANGES,
    FEATURE_HI,
    FEATURE_LO,
    FEATURES,
    HOLONOMIC_VY,
    KINDS,
    _raw_features,
    body_distance,
    body_parameters,
    physical_features,
    sample_bodies,
    save_body,
)
from compass.sim.embodiments import Embodiment, builtin_embodiments, get_embodiment, load_embodiment
from compass.sim.env import NavVecEnv
from compass.sim.simcfg import SimCfg


def _check_in_ranges(body: Embodiment) -> None:
    ranges = BODY_RANGES[body.kind]
    for key, value in body_parameters(body).items():
        if key in ranges:
            span = ranges[key]
            if key == "vy_max" and body.kind == "wheeled" and value > 0:
                span = HOLONOMIC_VY  # a holonomic wheeled body
            if key == "box_width" and body.kind == "humanoid":
                assert value >= body.footprint.length  # wider (shoulders) than deep
            elif key == "box_width":
                assert value <= body.footprint.length
            assert value in span, f"{body.name} ({body.kind}): {key} = {value} outside [{span.lo}, {span.hi}]"
        elif key.startswith("max_"):
            assert value == math.inf, f"{body.name}: a {body.kind} cannot fall, {key} = {value}"
        elif key != "camera_height_frac":
            assert value == 0.0, f"{body.name}: a {body.kind} has no {key}, got {value}"


BODIES = sample_bodies(90, seed=3)


def test_bodies_are_valid_robot_files_within_their_ranges(tmp_path):
    assert {b.kind for b in BODIES} == set(KINDS)
    for body in BODIES:
        _check_in_ranges(body)
        assert body.camera.forward <= 0.5 * (body.footprint.length or 2 * body.footprint.radius) + 1e-9
        loaded = load_embodiment(save_body(body, tmp_path))  # the robot loader validates it again
        assert loaded == body
    assert {b.locomotion.can_fall for b in BODIES if b.kind == "wheeled"} == {False}
    assert {b.locomotion.can_fall for b in BODIES if b.kind != "wheeled"} == {True}


def test_bodies_are_seeded():
    assert sample_bodies(12, seed=3) == BODIES[:12]
    other = sample_bodies(12, seed=4)
    assert [b.height for b in other] != [b.height for b in BODIES[:12]]
    assert len({b.name for b in BODIES}) == len(BODIES)


def test_bodies_cover_their_ranges():
    """300 bodies per kind come within 10 % of both ends of every range."""
    bodies = sample_bodies(900, seed=0)
    for kind in KINDS:
        values: dict[str, list[float]] = {}
        for body in (b for b in bodies if b.kind == kind):
            for key, value in body_parameters(body).items():
                values.setdefault(key, []).append(value)
        for key, span in BODY_RANGES[kind].items():
            if span.hi == span.lo:
                continue
            seen = np.array(values[key])
            margin = 0.1 * (span.hi - span.lo)
            assert seen.min() <= span.lo + margin, f"{kind}.{key}: lowest {seen.min()}"
            assert seen.max() >= span.hi - margin, f"{kind}.{key}: highest {seen.max()}"
    for kind in ("wheeled", "humanoid"):
        assert {b.footprint.shape for b in bodies if b.kind == kind} == {"circle", "box"}, kind
    assert {b.footprint.shape for b in bodies if b.kind == "quadruped"} == {"box"}
    assert any(b.limits.vy_max > 0 for b in bodies if b.kind == "wheeled")


def test_shipped_robots_lie_inside_the_generator_ranges():
    for name in builtin_embodiments():
        robot = get_embodiment(name)
        _check_in_ranges(robot)
        feats = physical_features(robot)
        assert len(feats) == len(FEATURES)
        assert min(feats) >= 0.0 and max(feats) <= 1.0, (name, feats)


def test_features_normalised_by_the_ranges_not_the_training_robots():
    for body in sample_bodies(900, seed=1):  # the ranges' corners bound every body, unclipped
        raw = np.array(_raw_features(body))
        finite = np.isfinite(raw)
        assert (raw[finite] >= FEATURE_LO[finite] - 1e-9).all(), body.name
        assert (raw[finite] <= FEATURE_HI[finite] + 1e-9).all(), body.name
    # the extremes of the ranges are reached: the normalisation is the ranges' extent
    every = np.array([physical_features(b) for b in sample_bodies(900, seed=0)])
    assert (every.min(0) < 0.15).all() and (every.max(0) > 0.85).all()
    assert FEATURE_LO[FEATURES.index("height")] == min(r["height"].lo for r in BODY_RANGES.values())
    # a generalist's embedding of a robot does not move when another robot joins training
    from compass.policies.loading import embedding_for

    h1 = get_embodiment("h1")
    four = embedding_for(h1, "physical", ["carter", "h1", "g1", "spot"])
    more = embedding_for(h1, "physical", ["carter", "h1", "g1", "spot", "digit"])
    assert torch.equal(four, more)
    assert torch.equal(four, torch.tensor(physical_features(h1), dtype=torch.float32))


def test_left_out_robots_have_no_near_twin():
    h1 = get_embodiment("h1")
    free = sample_bodies(60, seed=5, kinds=("humanoid",))
    near = min(body_distance(b, h1) for b in free)
    kept = sample_bodies(60, seed=5, kinds=("humanoid",), exclude=[h1], min_distance=near + 0.2)
    assert min(body_distance(b, h1) for b in kept) >= near + 0.2
    with pytest.raises(ValueError, match="no humanoid body at least 100"):
        sample_bodies(1, seed=5, kinds=("humanoid",), exclude=[h1], min_distance=100.0, max_tries=20)
    for bad in ({"kinds": ()}, {"kinds": ("tank",)}, {"min_distance": float("nan")}, {"max_tries": 0}):
        with pytest.raises(ValueError, match="need n|kinds must be"):
            sample_bodies(1, **bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("kind", KINDS)
def test_a_random_body_drives_in_the_simulator(tmp_path, kind):
    body = next(b for b in BODIES if b.kind == kind)
    path = save_body(body, tmp_path)
    env = NavVecEnv(
        SimCfg(num_envs=2, embodiment=str(path), scene="warehouse_single_rack", pool_size=1, render=False)
    )
    env.reset()
    for _ in range(5):
        _, reward, *_ = env.step(torch.tensor([[0.3, 0.0, 0.1]] * 2))
        assert torch.isfinite(reward).all()
    assert env.embodiment == body


def test_a_robot_file_beyond_its_ranges_is_refused_unless_allowed(tmp_path, monkeypatch, capsys):
    from compass.config import ConfigError
    from compass.sim.bodies import ALLOW_OUTSIDE_ENV, outside_ranges

    tall = dataclasses.replace(get_embodiment("g1"), name="tall", height=2.6)
    path = save_body(tall, tmp_path)
    assert outside_ranges(tall)[0] == "height = 2.6 outside the humanoid range [1, 2]"
    assert outside_ranges(tall, lambda field: field not in ("height", "camera.height")) == []
    assert all(outside_ranges(get_embodiment(n)) == [] for n in builtin_embodiments())
    monkeypatch.delenv(ALLOW_OUTSIDE_ENV, raising=False)
    with pytest.raises(
        ConfigError,
        match=r"tall.yaml: height = 2.6 outside the humanoid range \[1, 2\].*--allow-outside-ranges",
    ):
        get_embodiment(path)
    monkeypatch.setenv(ALLOW_OUTSIDE_ENV, "1")
    assert get_embodiment(path).height == 2.6
    assert get_embodiment(path).height == 2.6
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("warning: ") and "height = 2.6" in err[0]
