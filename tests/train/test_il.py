from __future__ import annotations

import dataclasses
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from compass.data.demos import DatasetError, RecordCfg, load_demos, record_demos
from compass.eval.evaluate import PolicyView, evaluate_scene, weighted_travel_time
from compass.models.world_model import BaseNavigator, WorldModelCfg, balanced_kl
from compass.policies.closed_loop import BasePolicy, TeacherPolicy
from compass.policies.loading import load_base_policy
from compass.policies.runs import latest_checkpoint, load_checkpoint, save_checkpoint
from compass.sim.env import POLICY_KEYS
from compass.teacher.controller import Teacher
from compass.train.il import ILCfg, SequenceData, sequence_losses, train_il
from tests.conftest import make_env, write_scene

TINY = WorldModelCfg(
    image_height=32,
    image_width=48,
    channels=(8, 8, 16, 16),
    embed_dim=32,
    speed_dim=8,
    deter_dim=32,
    stoch_dim=8,
    action_embed_dim=8,
    route_hidden=16,
    policy_dim=32,
    attn_heads=2,
    decoder_channels=8,
)
RECORD = RecordCfg(episodes=4, num_envs=4, pool_size=1, camera_height=32, camera_width=48, scene="office")


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> Path:
    return record_demos(RECORD, tmp_path_factory.mktemp("demos") / "demos.h5")


def _batch(b=3, t=4, cfg=TINY):
    g = torch.Generator().manual_seed(0)
    return {
        "rgb": torch.randint(
            0, 255, (b, t, cfg.image_height, cfg.image_width, 3), dtype=torch.uint8, generator=g
        ),
        "semantics": torch.randint(
            0, 8, (b, t, cfg.image_height, cfg.image_width), dtype=torch.uint8, generator=g
        ),
        "speed": torch.randn(b, t, 3, generator=g),
        "route": torch.randn(b, t, 10, 4, generator=g),
        "route_mask": torch.arange(10)[None, None].expand(b, t, 10) < 6,
        "prev_action": torch.randn(b, t, 3, generator=g) * 0.3,
        "action": torch.tanh(torch.randn(b, t, 3, generator=g)),
        "path": torch.randn(b, t, 5, 2, generator=g),
    }


def test_model_shapes_and_any_route_length():
    model = BaseNavigator(TINY)
    state = model.initial_state(2)
    rgb = torch.zeros(2, 32, 48, 3, dtype=torch.uint8)
    for segments in (1, 10, 23):
        out = model.step(
            state,
            rgb,
            torch.zeros(2, 3),
            torch.randn(2, segments, 4),
            torch.ones(2, segments, dtype=torch.bool),
            torch.zeros(2, 3),
        )
        assert out.action.shape == (2, 3) and out.path.shape == (2, 5, 2)
        assert out.policy_state.shape == (2, TINY.policy_dim)
        assert out.state.h.shape == (2, 32) and out.state.z.shape == (2, 8)
    assert (out.action.abs() <= torch.tensor(TINY.action_scale)).all()
    assert model.decode_semantics(out.state).shape == (2, 8, 32, 48)
    imagined = model.imagine(out.state, torch.zeros(2, 3, 3))
    assert len(imagined) == 3


def test_route_encoder_ignores_padding():
    model = BaseNavigator(TINY).eval()
    route = torch.randn(1, 4, 4)
    mask = torch.ones(1, 4, dtype=torch.bool)
    padded = torch.cat([route, torch.randn(1, 6, 4) * 100], 1)
    pmask = torch.cat([mask, torch.zeros(1, 6, dtype=torch.bool)], 1)
    a = model.route_encoder(route, mask)
    b = model.route_encoder(padded, pmask)
    assert torch.allclose(a, b)


def test_balanced_kl_is_zero_for_equal_and_positive_otherwise():
    m, s = torch.zeros(2, 4), torch.ones(2, 4)
    assert torch.allclose(balanced_kl(m, s, m, s), torch.zeros(2))
    # KL(N(1,1) || N(0,1)) = 0.5 per dim
    assert torch.allclose(balanced_kl(m + 1, s, m, s), torch.full((2,), 2.0))


def test_loss_falls_when_overfitting_a_small_batch():
    torch.manual_seed(0)
    model = BaseNavigator(TINY)
    cfg = ILCfg(model=TINY, seq_len=4)
    batch = _batch()
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    first = None
    for _ in range(60):
        res = sequence_losses(model, batch, cfg)
        opt.zero_grad()
        res["total"].backward()
        opt.step()
        first = first if first is not None else float(res["total"])
    last = float(sequence_losses(model, batch, cfg)["total"])
    assert last < 0.5 * first, (first, last)


def test_checkpoint_round_trip_gives_identical_outputs(tmp_path):
    torch.manual_seed(1)
    model = BaseNavigator(TINY)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    cfg = ILCfg(model=TINY, seq_len=4)
    batch = _batch()
    sequence_losses(model, batch, cfg)["total"].backward()
    opt.step()
    save_checkpoint(tmp_path, 1, model, opt, {"kind": "base", "config": dataclasses.asdict(cfg)})
    clone = BaseNavigator(TINY)
    opt2 = torch.optim.AdamW(clone.parameters(), lr=1e-3)
    meta, _ = load_checkpoint(latest_checkpoint(tmp_path), clone, opt2)
    assert meta["step"] == 1
    model.eval(), clone.eval()
    s = model.initial_state(3)
    args = (
        batch["rgb"][:, 0],
        batch["speed"][:, 0],
        batch["route"][:, 0],
        batch["route_mask"][:, 0],
        batch["prev_action"][:, 0],
    )
    assert torch.equal(model.step(s, *args).action, clone.step(s, *args).action)
    sa, sb = opt.state_dict()["state"], opt2.state_dict()["state"]
    assert sa.keys() == sb.keys()
    for k in sa:
        assert torch.equal(sa[k]["exp_avg"], sb[k]["exp_avg"]) and torch.equal(sa[k]["step"], sb[k]["step"])
    loaded = load_base_policy(tmp_path)
    assert torch.equal(loaded.step(s, *args).action, model.step(s, *args).action)


def test_demos_schema_and_content(demos):
    arrays, attrs = load_demos(demos)
    assert int(attrs["episodes"]) == 4 and len(arrays["action"]) == int(attrs["frames"])
    assert arrays["rgb"].shape[1:] == (32, 48, 3) and arrays["rgb"].dtype == np.uint8
    assert attrs["scene"] == "office" and attrs["embodiment"] == "carter"
    # episodes are contiguous, flagged, and all succeeded (failures are dropped by default)
    ep = arrays["episode"]
    assert np.all(np.diff(ep) >= 0) and arrays["first"].sum() == 4 and arrays["done"].sum() == 4
    assert arrays["success"].all()
    # labels are the teacher's clean action, within Carter's limits, vy = 0
    assert np.all(arrays["action"][:, 1] == 0) and np.all(np.abs(arrays["action"][:, 0]) <= 2.0)


def test_recording_resumes_and_keeps_what_was_written(tmp_path, demos):
    out = tmp_path / "d.h5"
    record_demos(RECORD, out)
    first, _ = load_demos(out, ("action", "episode"))
    record_demos(dataclasses.replace(RECORD, episodes=6), out)
    both, attrs = load_demos(out, ("action", "episode"))
    assert int(attrs["episodes"]) == 6
    assert np.array_equal(both["action"][: len(first["action"])], first["action"])
    with pytest.raises(DatasetError, match="different config"):
        record_demos(dataclasses.replace(RECORD, scene="warehouse_multi_rack"), out)


def test_bad_dataset_files_get_clear_errors(tmp_path, demos):
    with pytest.raises(DatasetError, match="file not found"):
        load_demos(tmp_path / "missing.h5")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not an hdf5 file at all")
    with pytest.raises(DatasetError, match="not a readable HDF5 file"):
        load_demos(junk)
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(demos.read_bytes()[: demos.stat().st_size // 3])
    with pytest.raises(DatasetError):
        load_demos(truncated)
    wrong = tmp_path / "wrong.h5"
    wrong.write_bytes(demos.read_bytes())
    with h5py.File(wrong, "a") as f:
        del f["action"]
        f.create_dataset("action", data=np.zeros((int(f.attrs["frames"]), 2), np.float32))
    with pytest.raises(DatasetError, match=r"dataset 'action' is float32\[2\], expected float32\[3\]"):
        load_demos(wrong)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.create_dataset("x", data=np.zeros(3))
    with pytest.raises(DatasetError, match="schema_version"):
        load_demos(other)


def test_teacher_detours_around_a_wall(tmp_path):
    # a wall between start and goal with gaps only at its ends
    path = write_scene(tmp_path / "detour.yaml", [{"center": [6.0, 6.0, 1.0], "size": [0.2, 8.0, 2.0]}])
    env = make_env(path, render=False)
    env.place([0], torch.tensor([[4.5, 6.0, 0.0]]), torch.tensor([[7.5, 6.0, 0.0]]), instance=0)
    teacher = Teacher(env)
    for _ in range(256):
        _, _, term, trunc, info = env.step(teacher.act())
        if term[0] or trunc[0]:
            break
    assert bool(info["success"][0]), info
    path_len = float(np.linalg.norm(np.diff(teacher.paths[0], axis=0), axis=1).sum())
    assert path_len > 8.0  # around the wall, not through it


def test_evaluation_never_shows_privileged_observations(tmp_path, open_scene):
    seen: set[str] = set()

    class Spy:
        def reset(self, mask):
            pass

        def act(self, obs):
            seen.update(obs)
            with pytest.raises(KeyError, match="privileged"):
                obs["depth"]
            return torch.zeros(obs["rgb"].shape[0], 3)

    res, records = evaluate_scene(
        lambda env: Spy(),
        "carter",
        open_scene,
        trials=2,
        num_envs=2,
        show_progress=False,
        pool_size=1,
    )
    assert seen == set(POLICY_KEYS)
    assert res.trials == 2 and len(records) == 2
    view = PolicyView({"rgb": torch.zeros(1), "pose": torch.zeros(1)})
    assert list(view) == ["rgb"]


def test_weighted_travel_time_matches_paper_definition():
    # 2 of 4 trials succeed in 10 s and 20 s: WTT = 30 / 0.5 = 60 at 4 trials -> x160 for 640
    assert weighted_travel_time([10.0, 20.0], 4, scale_to=4) == 60.0
    assert weighted_travel_time([10.0, 20.0], 4) == 60.0 * 160
    assert weighted_travel_time([], 4) is None


def test_training_resumes_after_a_kill_identically(tmp_path, demos):
    cfg = ILCfg(model=TINY, steps=6, batch_size=2, seq_len=4, eval_every=3, checkpoint_every=3)
    straight = train_il(demos, tmp_path / "a", cfg, show_progress=False)

    class Killed(Exception):
        pass

    def kill_at_4(step, _):
        if step == 4:  # after the step-3 checkpoint, before step 4's
            raise Killed

    with pytest.raises(Killed):
        train_il(demos, tmp_path / "b", cfg, show_progress=False, on_step=kill_at_4)
    resumed = train_il(demos, tmp_path / "b", cfg, show_progress=False)
    a, b = load_base_policy(straight), load_base_policy(resumed)
    for (na, pa), (_, pb) in zip(a.state_dict().items(), b.state_dict().items(), strict=True):
        assert torch.allclose(pa, pb, atol=1e-6), na
    assert (tmp_path / "b" / "world_model.png").is_file()


def test_base_policy_runs_in_closed_loop(tmp_path, demos, open_scene):
    cfg = ILCfg(model=TINY, steps=2, batch_size=2, seq_len=4, eval_every=2, checkpoint_every=2)
    model = load_base_policy(train_il(demos, tmp_path / "run", cfg, show_progress=False))
    from compass.sim.camera import CameraCfg

    res, _ = evaluate_scene(
        lambda env: BasePolicy(model, env.num_envs),
        "h1",
        open_scene,
        trials=3,
        num_envs=3,
        camera=CameraCfg(32, 48),
        pool_size=1,
        show_progress=False,
    )
    assert res.trials == 3
    assert abs(res.sr + res.collision_rate + res.fall_rate + res.timeout_rate - 1.0) < 1e-9


def test_sequence_windows_stay_inside_episodes(demos):
    arrays, _ = load_demos(demos)
    data = SequenceData(arrays, np.unique(arrays["episode"]), 5)
    ep = torch.from_numpy(arrays["episode"])
    idx = data.starts[:, None] + torch.arange(5)
    assert bool((ep[idx] == ep[idx[:, :1]]).all())


def test_evaluation_counts_every_trial_and_skips_finished_envs(open_scene):
    sizes: list[int] = []

    class Still:
        def reset(self, mask):
            pass

        def act(self, obs, ids=None):
            sizes.append(obs["rgb"].shape[0] if ids is None else len(ids))
            return torch.zeros(obs["rgb"].shape[0], 3)

    res, records = evaluate_scene(
        lambda env: Still(), "carter", open_scene, trials=5, num_envs=3, show_progress=False,
        pool_size=1, episode_length=4,
    )  # fmt: skip
    # every episode times out after 4 steps: 3 envs run trials 1-3, then two run 4-5 and one is parked
    assert res.trials == 5 and res.timeout_rate == 1.0
    assert [r["travel_time"] for r in records] == pytest.approx([0.4] * 5)
    assert sizes == [3] * 4 + [2] * 4


def test_evaluation_splits_sr_by_whether_the_straight_line_is_blocked(tmp_path):
    # a room split by a wall with gaps at its ends: some tasks need a detour, some do not
    scene = write_scene(tmp_path / "wall.yaml", [{"center": [6.0, 6.0, 1.0], "size": [0.2, 8.0, 2.0]}])
    res, records = evaluate_scene(
        lambda env: TeacherPolicy(env), "carter", scene, trials=16, num_envs=8, show_progress=False,
        pool_size=1, seed=3,
    )  # fmt: skip
    blocked = [r for r in records if r["route_blocked"]]
    clear = [r for r in records if not r["route_blocked"]]
    assert blocked and clear
    assert res.route_blocked_rate == pytest.approx(len(blocked) / 16)
    assert res.sr_route_blocked == pytest.approx(np.mean([r["success"] for r in blocked]))
    assert res.sr_route_clear == pytest.approx(np.mean([r["success"] for r in clear]))
    assert res.sr_route_blocked > 0.5  # the teacher plans round the wall


def test_shards_split_the_episodes_and_load_as_one_dataset(tmp_path, demos):
    cfg = dataclasses.replace(RECORD, episodes=5, shards=2)
    a, b = cfg.shard(0), cfg.shard(1)
    assert (a.episodes, b.episodes) == (3, 2) and a.shards == b.shards == 1
    assert a.seed == RECORD.seed and b.seed != a.seed and a.config_hash != b.config_hash
    with pytest.raises(ValueError, match="shards"):
        dataclasses.replace(RECORD, episodes=2, shards=3)
    folder = tmp_path / "shards"
    folder.mkdir()
    (folder / "shard_0.h5").write_bytes(demos.read_bytes())
    (folder / "shard_1.h5").write_bytes(demos.read_bytes())
    one, one_attrs = load_demos(demos)
    both, attrs = load_demos(folder)
    n, eps = int(one_attrs["frames"]), int(one_attrs["episodes"])
    assert int(attrs["episodes"]) == 2 * eps and int(attrs["frames"]) == 2 * n and int(attrs["shards"]) == 2
    assert np.array_equal(both["rgb"][n:], one["rgb"]) and np.array_equal(both["action"][:n], one["action"])
    assert np.array_equal(both["episode"][n:], one["episode"] + eps)  # ids follow on
    assert len(np.unique(both["episode"])) == 2 * eps
    with pytest.raises(DatasetError, match="no demonstration files"):
        load_demos(tmp_path)  # a folder without *.h5 (the shards are one level down)
