"""ONNX export, the ONNX Runtime ``Navigator`` and closing the loop through it."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap

import numpy as np
import onnx
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from compass.cli import main
from compass.config import ConfigError
from compass.data.specialists import SpecialistRecordCfg, record_specialist
from compass.eval.evaluate import evaluate_scene
from compass.eval.play import NavigatorPolicy
from compass.export import export_onnx, write_onnx
from compass.models.world_model import WorldState
from compass.policies.closed_loop import policy_factory
from compass.policies.steps import build_step, example_inputs
from compass.runtime import Navigator, Status
from compass.sim.env import NavVecEnv
from compass.sim.simcfg import CameraCfg, SimCfg
from compass.train.distill import DistillCfg, train_distill
from compass.train.residual_rl import ResidualPPOCfg, train_residual

CAMERA = CameraCfg(32, 48)


@pytest.fixture(scope="module")
def runs(tmp_path_factory, tiny_base_run):
    """Tiny base, h1 specialist and physical generalist run folders."""
    root = tmp_path_factory.mktemp("export")
    base = tiny_base_run
    rl_cfg = ResidualPPOCfg(
        embodiment="h1",
        scene="office",
        num_envs=4,
        pool_size=1,
        steps_per_env=4,
        iterations=1,
        checkpoint_every=1,
    )
    spec = train_residual(base, root / "rl_h1", rl_cfg, show_progress=False)
    record_specialist(spec, root / "data" / "h1.h5", SpecialistRecordCfg(episodes=2, num_envs=2, pool_size=1))
    gen = train_distill(root / "data", root / "gen", DistillCfg(steps=20, batch_size=32), show_progress=False)
    return {"root": root, "base": base, "specialist": spec, "generalist": gen}


@pytest.fixture(scope="module")
def models(runs):
    root = runs["root"]
    return {
        "base": export_onnx(runs["base"], root / "base.onnx"),
        "specialist": export_onnx(runs["specialist"], root / "h1.onnx"),
        "generalist": export_onnx(runs["generalist"], root / "gen_h1.onnx", "h1"),
    }


def _env(embodiment="h1", n=2, seed=3):
    cfg = SimCfg(
        num_envs=n,
        embodiment=embodiment,
        scene="warehouse_multi_rack",
        pool_size=1,
        camera=CAMERA,
        seed=seed,
        final_observation=False,
    )
    return NavVecEnv(cfg)


def test_export_graph_interface(models):
    for kind, path in models.items():
        model = onnx.load(str(path))
        assert max(o.version for o in model.opset_import if o.domain in ("", "ai.onnx")) >= 17
        inputs = [i.name for i in model.graph.input]
        outputs = [o.name for o in model.graph.output]
        assert outputs == ["action", "h_out", "z_out"]
        assert inputs[:4] == ["rgb", "speed", "route", "route_mask"]
        assert {"prev_action", "h", "z"} <= set(inputs)
        assert ("goal_heading" in inputs) == (kind != "base")
        assert ("embedding" in inputs) == (kind == "generalist")
        meta = json.loads({p.key: p.value for p in model.metadata_props}["compass"])
        assert meta["image"] == [32, 48] and meta["embodiment"] == ("carter" if kind == "base" else "h1")


@pytest.mark.parametrize("kind", ["base", "specialist", "generalist"])
def test_onnx_runtime_matches_pytorch_in_closed_loop(runs, models, kind):
    """50 steps driven by the ONNX Navigator; the PyTorch policy sees the same observations."""
    env = _env()
    _, factory = policy_factory(str(runs[kind]))
    reference, runtime = factory(env), NavigatorPolicy(env, models[kind])
    obs, _ = env.reset()
    everyone = torch.ones(env.num_envs, dtype=torch.bool)
    reference.reset(everyone)
    runtime.reset(everyone)
    worst = 0.0
    for _ in range(50):
        command = runtime.act(obs)
        assert all(c is not None and c.ok for c in runtime.last)
        with torch.no_grad():
            expected = env.loco.clip(reference.act(obs))
        worst = max(worst, float((command - expected).abs().max()))
        obs, _, term, trunc, _ = env.step(command)
        done = term | trunc
        if done.any():
            reference.reset(done)
            runtime.reset(done)
    env.close()
    assert worst <= 1e-4


def test_parity_with_a_large_residual(runs, tmp_path):
    """Perturb the residual actor so a_res matters, export, and compare ORT with the torch step."""
    import onnxruntime as ort

    step, info = build_step(runs["specialist"], None)
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for p in step.mlp.parameters():
            p.add_(0.3 * torch.randn(p.shape, generator=gen))
    path = write_onnx(step, info, tmp_path / "perturbed.onnx")
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    names = [i.name for i in session.get_inputs()]
    feeds = {k: v.numpy() for k, v in example_inputs(info, batch=3).items()}
    rng = np.random.default_rng(0)
    feeds["rgb"] = rng.integers(0, 256, feeds["rgb"].shape, dtype=np.uint8)
    worst, residual_size = 0.0, 0.0
    for _ in range(50):
        feeds["speed"] = rng.normal(0, 0.5, (3, 3)).astype(np.float32)
        with torch.no_grad():
            expected, h, z = step(*[torch.from_numpy(feeds[k]) for k in names])
            base_action = step.base.step(
                WorldState(torch.from_numpy(feeds["h"]), torch.from_numpy(feeds["z"])),
                *[torch.from_numpy(feeds[k]) for k in ("rgb", "speed", "route", "route_mask", "prev_action")],
            ).action
        got, h_ort, z_ort = session.run(None, {k: feeds[k] for k in names})
        worst = max(
            worst, float(np.abs(got - expected.numpy()).max()), float(np.abs(h_ort - h.numpy()).max())
        )
        residual_size = max(residual_size, float((expected - base_action).abs().max()))
        feeds.update(prev_action=got, h=h_ort, z=z_ort)
    assert residual_size > 1e-2
    assert worst <= 1e-4


def test_play_matches_eval_of_the_pytorch_policy(runs, models):
    _, factory = policy_factory(str(runs["specialist"]))
    kwargs = dict(trials=6, num_envs=3, seed=1000, camera=CAMERA, pool_size=1, show_progress=False)
    torch_res, torch_trials = evaluate_scene(factory, "h1", "office", **kwargs)
    onnx_res, onnx_trials = evaluate_scene(
        lambda env: NavigatorPolicy(env, models["specialist"]), "h1", "office", **kwargs
    )
    assert onnx_res.trials == torch_res.trials == 6
    differing = sum(a["success"] != b["success"] for a, b in zip(torch_trials, onnx_trials, strict=True))
    assert differing <= 1


def test_export_and_play_cli(runs, tmp_path, capsys):
    out = tmp_path / "g.onnx"
    assert main(["export", "--policy", str(runs["generalist"]), "--embodiment", "h1", "--out", str(out)]) == 0
    assert "generalist-physical for h1" in capsys.readouterr().out
    video = tmp_path / "play.gif"
    args = ["play", "--model", str(out), "--embodiment", "h1", "--scene", "office", "--out", str(video)]
    assert main([*args, "--trials", "2", "--num-envs", "2", "--steps", "4"]) == 0
    assert video.stat().st_size > 0 and "office" in capsys.readouterr().out
    assert main(["export", "--policy", str(runs["generalist"]), "--out", str(tmp_path / "x.onnx")]) == 2
    assert "needs --embodiment" in capsys.readouterr().err
    assert main(["export", "--policy", str(runs["base"]), "--out", str(tmp_path / "x.pt")]) == 2
    assert main(["play", "--model", str(tmp_path / "missing.onnx")]) == 2
    assert not (tmp_path / "x.onnx").exists()


def test_export_errors(runs, tmp_path):
    with pytest.raises(ConfigError, match="trained for 'h1'"):
        export_onnx(runs["specialist"], tmp_path / "s.onnx", "g1")
    with pytest.raises(ConfigError, match="opset"):
        export_onnx(runs["base"], tmp_path / "b.onnx", opset=13)


# --- Navigator ------------------------------------------------------------------------------------


def _valid(t: float = 0.0):
    rgb = np.full((32, 48, 3), 128, dtype=np.uint8)
    return rgb, np.array([0.2, 0.0, 0.1]), np.array([1.0, 1.0, 0.3]), t


def test_navigator_contract(models, tmp_path):
    nav = Navigator(models["specialist"], "h1")
    cmd = nav.step(*_valid(0.0))
    assert cmd.status is Status.NO_GOAL and cmd.is_zero
    nav.set_goal((4.0, 2.0, 0.0))
    cmd = nav.step(*_valid(0.1))
    assert cmd.ok and not cmd.is_zero
    assert nav.embodiment.limits.vx_min <= cmd.vx <= nav.embodiment.limits.vx_max
    assert np.abs(nav.h).sum() > 0
    assert nav.step(*_valid(0.1)).status is Status.INVALID_INPUT  # same stamp again
    assert nav.step(*_valid(0.05)).status is Status.INVALID_INPUT  # out of order
    rgb, speed, pose, _ = _valid()
    assert "NaN" in nav.step(rgb, [np.nan, 0, 0], pose, 0.2).reason
    assert "shape" in nav.step(rgb[:, :10], speed, pose, 0.2).reason
    assert nav.step(rgb.astype(np.float32), speed, pose, 0.2).status is Status.INVALID_INPUT  # 128.0 > 1
    assert nav.step(rgb.astype(np.float32) / 255.0, speed, pose, 0.2).ok
    stale = nav.step(*_valid(5.0))  # 4.8 s gap: the world model's memory is stale
    assert stale.status is Status.STALE and stale.is_zero and np.abs(nav.h).sum() == 0
    assert nav.step(*_valid(5.1)).ok
    nav.set_goal((0.0, 0.0, 1.0))  # a new goal resets the recurrent state
    assert np.abs(nav.h).sum() == 0 and np.abs(nav.prev_action).sum() == 0
    with pytest.raises(ValueError, match="goal"):
        nav.set_goal((np.inf, 0.0, 0.0))
    assert nav.step(*_valid(6.0)).status is Status.NO_GOAL


def test_navigator_clock_and_tolerance(models):
    now = [10.0]
    nav = Navigator(models["base"], "h1", clock=lambda: now[0], max_age_s=0.3, goal_tolerance=0.5)
    nav.set_goal((3.0, 0.0, 0.0))
    assert nav.step(*_valid(9.9)).ok
    now[0] = 11.0
    old = nav.step(*_valid(10.0))
    assert old.status is Status.STALE and "old" in old.reason
    rgb, speed, _, _ = _valid()
    gap = nav.step(rgb, speed, np.array([2.8, 0.1, 0.0]), 10.9)  # 1 s after the last accepted step
    assert gap.status is Status.STALE and "since the previous step" in gap.reason
    near = nav.step(rgb, speed, np.array([2.8, 0.1, 0.0]), 10.95)
    assert near.status is Status.GOAL_REACHED and near.is_zero


def test_navigator_construction_errors(models, tmp_path):
    with pytest.raises(FileNotFoundError):
        Navigator(tmp_path / "none.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    with pytest.raises(ValueError, match="cannot load"):
        Navigator(junk)
    with pytest.raises(ValueError, match="exported for 'h1'"):
        Navigator(models["specialist"], "g1")
    assert Navigator(models["base"], "spot").embodiment.name == "spot"  # the base runs on any robot


def test_runtime_needs_no_pytorch(models):
    code = textwrap.dedent(
        f"""
        import sys
        sys.modules["torch"] = None  # any import of torch now fails
        import numpy as np
        from compass.runtime import Navigator
        nav = Navigator({str(models["generalist"])!r}, "h1")
        nav.set_goal((3.0, 1.0, 0.0))
        cmd = nav.step(np.zeros((32, 48, 3), np.uint8), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
        assert cmd.ok, cmd
        print("ok", cmd.vx)
        """
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("ok")


GARBAGE = st.one_of(
    st.none(),
    st.text(max_size=5),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=5).filter(lambda v: len(v) != 3),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=2),
    st.complex_numbers(),
)
BAD_FLOAT = st.sampled_from([math.nan, math.inf, -math.inf, 1e6, -1e9])
BAD_VECTOR = st.one_of(
    GARBAGE,
    st.lists(st.floats(-1, 1), min_size=0, max_size=2),
    st.lists(st.floats(-1, 1), min_size=4, max_size=6),
    st.tuples(BAD_FLOAT, st.floats(-1, 1), st.floats(-1, 1)),
    st.tuples(st.floats(-1, 1), st.floats(-1, 1), BAD_FLOAT),
    hnp.arrays(np.float64, st.sampled_from([(3, 1), (1, 3), (2,), (0,)]), elements=st.floats(-1, 1)),
)
BAD_IMAGE = st.one_of(
    GARBAGE,
    hnp.arrays(np.uint8, st.sampled_from([(48, 32, 3), (32, 48), (32, 48, 4), (1, 32, 48, 3), (0,)])),
    hnp.arrays(st.sampled_from([np.int32, np.int64, np.bool_, np.uint16]), (32, 48, 3)),
    hnp.arrays(np.float32, (32, 48, 3), elements=st.sampled_from([math.nan, math.inf, -0.5, 2.0, 255.0])),
)
BAD_STAMP = st.one_of(
    st.none(),
    st.text(max_size=3),
    st.booleans(),
    st.sampled_from([math.nan, math.inf, -math.inf]),
    st.floats(-1e6, 1.0),  # not after the previous step's stamp (1.0)
    st.complex_numbers(),
    st.lists(st.floats(), max_size=2),
)


@pytest.fixture(scope="module")
def fuzz_nav(models):
    return Navigator(models["generalist"], "h1")


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(which=st.sampled_from(["rgb", "speed", "pose", "stamp"]), data=st.data())
def test_fuzz_navigator_never_raises_and_never_moves_on_garbage(fuzz_nav, which, data):
    nav = fuzz_nav
    nav.set_goal((3.0, -1.0, 0.5))
    assert nav.step(*_valid(1.0)).ok  # a good step first, so the robot was moving
    rgb, speed, pose, _ = _valid()
    stamp = 1.1
    if which == "rgb":
        rgb = data.draw(BAD_IMAGE)
    elif which == "speed":
        speed = data.draw(BAD_VECTOR)
    elif which == "pose":
        pose = data.draw(BAD_VECTOR)
    else:
        stamp = data.draw(BAD_STAMP)
    cmd = nav.step(rgb, speed, pose, stamp)
    assert cmd.is_zero and not cmd.ok and cmd.reason
    assert cmd.status in (Status.INVALID_INPUT, Status.STALE)
    assert np.abs(nav.prev_action).sum() == 0  # the stop is what the model sees as the last command


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    rgb=hnp.arrays(np.uint8, (32, 48, 3)),
    speed=st.tuples(*[st.floats(-1.0, 1.0)] * 3),
    pose=st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-10, 10)),
    dt=st.floats(0.01, 0.5),
)
def test_fuzz_valid_inputs_give_commands_within_limits(fuzz_nav, rgb, speed, pose, dt):
    nav = fuzz_nav
    nav.set_goal((3.0, -1.0, 0.5))
    first = nav.step(rgb, speed, pose, 0.0)
    second = nav.step(rgb, speed, pose, dt)
    lim = nav.embodiment.limits
    for cmd in (first, second):
        assert cmd.ok, cmd.reason
        assert lim.vx_min - 1e-6 <= cmd.vx <= lim.vx_max + 1e-6
        assert abs(cmd.vy) <= lim.vy_max + 1e-6 and abs(cmd.wz) <= lim.wz_max + 1e-6


def test_navigator_refuses_a_stamp_far_in_the_future_without_making_it_the_reference(models):
    nav = Navigator(models["specialist"], "h1")
    nav.set_goal((4.0, 2.0, 0.0))
    rgb, speed, pose, _ = _valid()
    assert nav.step(rgb, speed, pose, 0.1).ok
    glitch = nav.step(rgb, speed, pose, 0.2e9)  # nanoseconds sent as seconds
    assert glitch.status is Status.INVALID_INPUT and glitch.is_zero and "max_jump_s" in glitch.reason
    assert nav.step(rgb, speed, pose, 0.2).ok  # the next good stamp runs: no reset() needed
    # a real pause: the first stamp after it is refused, the one that follows confirms it
    assert nav.step(rgb, speed, pose, 300.0).status is Status.INVALID_INPUT
    assert nav.step(rgb, speed, pose, 300.1).status is Status.STALE  # state reset, new reference
    assert nav.step(rgb, speed, pose, 300.2).ok


def test_load_builds_every_kind_from_its_metadata_without_a_simulator(runs, monkeypatch):
    """``compass.policies.loading.load``: one entry for every kind; a specialist needs no env."""
    from safetensors.torch import load_file

    import compass.sim.env
    from compass.policies.loading import load
    from compass.policies.runs import latest_checkpoint

    def no_simulator(*args, **kwargs):
        raise AssertionError("loading a policy built a simulator")

    monkeypatch.setattr(compass.sim.env.NavVecEnv, "__init__", no_simulator)
    base, spec, gen = load(runs["base"]), load(runs["specialist"]), load(runs["generalist"])
    assert (base.kind, base.name) == ("base", "base")
    assert (spec.kind, spec.name) == ("residual", "specialist") and spec.specialist is not None
    assert spec.specialist.cfg.embodiment == "h1" and spec.specialist.cfg.residual
    assert (gen.kind, gen.name) == ("generalist", "generalist-physical") and gen.generalist is not None
    assert gen.generalist.trained == ["h1"]
    # the actor holds exactly the actor's half of the specialist's stored weights
    weights = load_file(str(latest_checkpoint(runs["specialist"]) / "model.safetensors"))
    actor = spec.specialist.actor.state_dict()
    assert actor and all(torch.equal(v, weights[f"actor.{k}"]) for k, v in actor.items())
