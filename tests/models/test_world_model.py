"""``compass.models.world_model``: the base navigator's shapes, route encoder and KL."""

from __future__ import annotations

import torch

from compass.models.world_model import BaseNavigator, balanced_kl
from tests.conftest import TINY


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


def test_a_sequence_encoded_in_one_batch_steps_as_frame_by_frame():
    # IL encodes all (B, T) frames in one image-encoder call and hands each step its embedding
    torch.manual_seed(0)
    model = BaseNavigator(TINY).eval()
    b, t = 3, 4
    rgb = torch.randint(0, 256, (b, t, TINY.image_height, TINY.image_width, 3), dtype=torch.uint8)
    embeds = model.image_encoder(rgb.flatten(0, 1)).unflatten(0, (b, t))
    speed, prev = torch.randn(b, 3), torch.randn(b, 3)
    route, mask = torch.randn(b, 6, 4), torch.ones(b, 6, dtype=torch.bool)
    state = model.initial_state(b)
    for k in range(t):
        alone = model.step(state, rgb[:, k], speed, route, mask, prev)
        given = model.step(state, rgb[:, k], speed, route, mask, prev, image_embed=embeds[:, k])
        torch.testing.assert_close(given.action, alone.action, rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(given.post_mean, alone.post_mean, rtol=1e-5, atol=1e-5)
        state = alone.state
    other = model.step(state, rgb[:, 0], speed, route, mask, prev, image_embed=embeds[:, -1])
    assert not torch.allclose(
        other.post_mean, model.step(state, rgb[:, 0], speed, route, mask, prev).post_mean
    )
