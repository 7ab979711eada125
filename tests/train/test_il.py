"""``compass.train.il``: imitation learning of the base policy (losses, windows, resume)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from compass.data.demos import load_demos
from compass.models.world_model import BaseNavigator
from compass.policies.loading import load_base_policy
from compass.train.config import ILCfg
from compass.train.il import SequenceData, sequence_losses, train_il
from tests.conftest import TINY, tiny_batch


def test_loss_falls_when_overfitting_a_small_batch():
    torch.manual_seed(0)
    model = BaseNavigator(TINY)
    cfg = ILCfg(model=TINY, seq_len=4)
    batch = tiny_batch()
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


def test_training_resumes_after_a_kill_identically(tmp_path, tiny_demos, monkeypatch):
    from compass import threads

    # bit-reproducible with a fixed thread count only: without one, threads.adapt() resizes the
    # pool to what other work leaves free (an earlier CLI test unfixes it), and sums change order
    monkeypatch.setenv(threads.ENV_VAR, str(torch.get_num_threads()))
    cfg = ILCfg(model=TINY, steps=6, batch_size=2, seq_len=4, eval_every=3, checkpoint_every=3)
    straight = train_il(tiny_demos, tmp_path / "a", cfg, show_progress=False)

    class Killed(Exception):
        pass

    def kill_at_4(step, _):
        if step == 4:  # after the step-3 checkpoint, before step 4's
            raise Killed

    with pytest.raises(Killed):
        train_il(tiny_demos, tmp_path / "b", cfg, show_progress=False, on_step=kill_at_4)
    resumed = train_il(tiny_demos, tmp_path / "b", cfg, show_progress=False)
    a, b = load_base_policy(straight), load_base_policy(resumed)
    for (na, pa), (_, pb) in zip(a.state_dict().items(), b.state_dict().items(), strict=True):
        assert torch.allclose(pa, pb, atol=1e-6), na
    assert (tmp_path / "b" / "world_model.png").is_file()


def test_sequence_windows_stay_inside_episodes(tiny_demos):
    arrays, _ = load_demos(tiny_demos)
    data = SequenceData(arrays, np.unique(arrays["episode"]), 5)
    ep = torch.from_numpy(arrays["episode"])
    assert len(data.starts) > 0
    idx = data.starts[:, None] + torch.arange(5)
    assert bool((ep[idx] == ep[idx[:, :1]]).all())


def test_batched_encoding_gives_the_frame_by_frame_losses():
    # sequence_losses encodes every frame and decodes every decoded step in one call each;
    # the reference below is the plain loop, one encoder and one decoder call per step
    from compass.models.world_model import balanced_kl, semantic_loss
    from compass.train.il import frame

    torch.manual_seed(0)
    model = BaseNavigator(TINY).eval()
    cfg = ILCfg(model=TINY, seq_len=4, semantic_steps=2)
    batch = tiny_batch()
    got = sequence_losses(model, batch, cfg, sample=False)

    b, t = batch["action"].shape[:2]
    weights = torch.tensor(cfg.semantic_class_weights[: got["semantic_logits"].shape[1]])
    state, act, kl, sem, logits = model.initial_state(b), 0.0, 0.0, 0.0, None
    for k in range(t):
        step = model.step_obs(state, frame(batch, k))
        state = step.state
        act += float((step.action - batch["action"][:, k]).abs().sum(-1).mean())
        kl += float(
            balanced_kl(step.post_mean, step.post_std, step.prior_mean, step.prior_std, cfg.kl_alpha).mean()
        )
        if k in (t - 1, t - 1 - t // 2):
            logits = model.decode_semantics(state)
            sem += float(semantic_loss(logits, batch["semantics"][:, k], weights)) * t / 2
    assert float(got["action"]) == pytest.approx(act / t, rel=1e-5)
    assert float(got["kl"]) == pytest.approx(kl / t, rel=1e-5)
    assert float(got["semantic"]) == pytest.approx(sem / t, rel=1e-5)
    assert logits is not None
    torch.testing.assert_close(got["semantic_logits"], logits, rtol=1e-4, atol=1e-5)
