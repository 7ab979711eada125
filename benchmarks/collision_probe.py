r"""Does the base's policy state know a collision is coming? Linear probes, held-out AUC (JSON).

Drives the frozen base alone (zero residual, as PPO's first iteration) on the residual-RL
task for ``--steps`` control steps of ``--envs`` envs and labels each step 1 when that env's
episode ends in a collision within the next ``--horizon`` steps. Three logistic-regression
probes are fitted on the first three quarters of the envs and scored (ROC AUC) on the rest:

- ``auc_policy_state``: on p_hat = [p_t, goal heading], all the residual actor sees;
- ``auc_depth``: on the log depth image min-pooled 4x (16 x 24), the depth critic's input;
- ``auc_both``: on both.

If ``auc_both`` is well above ``auc_policy_state``, the depth image holds collision cues that
a linear read-out of p_t misses: a residual actor that also saw depth might use them.

    python benchmarks/collision_probe.py --base runs/standard/il --embodiment h1 [--steps 500]
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import torch
import torch.nn.functional as F

from compass import threads
from compass.models.residual import min_pool
from compass.policies.loading import load
from compass.presets import DEFAULT_PRESET, PRESETS, get_preset
from compass.train.residual_env import ResidualNavEnv


def collision_labels(done: torch.Tensor, collided: torch.Tensor, horizon: int) -> torch.Tensor:
    """(T, N) 1.0 where the env's episode ends in a collision within ``horizon`` steps (this one counts)."""
    steps, n = done.shape
    y = torch.zeros(steps, n)
    for i in range(n):
        left: int | None = None  # steps until this episode's collision, None if it ends otherwise
        for t in range(steps - 1, -1, -1):
            if done[t, i]:
                left = 0 if collided[t, i] else None
            elif left is not None:
                left += 1
            y[t, i] = float(left is not None and left < horizon)
    return y


def roc_auc(score: torch.Tensor, label: torch.Tensor) -> float:
    """Area under the ROC curve (Mann-Whitney; ties broken by order)."""
    order = torch.argsort(score)
    ranks = torch.arange(1, len(score) + 1, dtype=torch.float64)
    pos = label[order].bool()
    npos, nneg = int(pos.sum()), int((~pos).sum())
    if npos == 0 or nneg == 0:
        return float("nan")
    return float((ranks[pos].sum() - npos * (npos + 1) / 2) / (npos * nneg))


def probe_auc(x: torch.Tensor, y: torch.Tensor, train: torch.Tensor, epochs: int = 600) -> float:
    """Held-out AUC of an L2-regularised logistic regression on ``x`` (T, N, F) for ``y`` (T, N)."""
    xtr, ytr = x[:, train].flatten(0, 1), y[:, train].flatten()
    xte, yte = x[:, ~train].flatten(0, 1), y[:, ~train].flatten()
    mu, sd = xtr.mean(0), xtr.std(0) + 1e-6
    xtr, xte = (xtr - mu) / sd, (xte - mu) / sd
    w = torch.zeros(x.shape[-1], requires_grad=True)
    b = torch.zeros(1, requires_grad=True)
    opt = torch.optim.Adam([w, b], lr=0.01)
    for _ in range(epochs):
        opt.zero_grad()
        loss = F.binary_cross_entropy_with_logits(xtr @ w + b, ytr) + 1e-3 * (w**2).sum()
        loss.backward()
        opt.step()
    with torch.no_grad():
        return roc_auc(xte @ w + b, yte)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--base", default="runs/standard/il")
    parser.add_argument("--embodiment", default="h1")
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--horizon", type=int, default=5)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    if args.envs < 4 or args.steps <= args.horizon:
        parser.error("need --envs >= 4 and --steps > --horizon")
    threads.configure(args.threads)
    base = load(args.base).base
    rl = replace(get_preset(args.preset).rl, embodiment=args.embodiment, num_envs=args.envs, seed=args.seed)
    cfg = rl.sim_cfg(get_preset(args.preset).camera)
    env = ResidualNavEnv(cfg, base)
    obs = env.get_observations()
    zero = torch.zeros(args.envs, env.num_actions)
    states, depths, dones, collisions = [], [], [], []
    for _ in range(args.steps):
        states.append(obs["policy"].clone())
        depths.append(torch.log(min_pool(env._obs["depth"].float()[:, None], 4).clamp_min(0.1)).flatten(1))
        obs, _, done, extras = env.step(zero)
        dones.append(done.clone())
        collisions.append(extras["infos"]["collision"].clone() & done)
    done_t, coll_t = torch.stack(dones), torch.stack(collisions)
    y = collision_labels(done_t, coll_t, args.horizon)[: -args.horizon]
    p = torch.stack(states)[: -args.horizon]
    d = torch.stack(depths)[: -args.horizon]
    train = torch.arange(args.envs) < (3 * args.envs) // 4
    print(
        json.dumps(
            {
                "base": args.base,
                "embodiment": args.embodiment,
                "samples": int(y.numel()),
                "positive_share": round(float(y.mean()), 4),
                "episodes_ended_by_collision": int(coll_t.sum()),
                "auc_policy_state": round(probe_auc(p, y, train), 3),
                "auc_depth": round(probe_auc(d, y, train), 3),
                "auc_both": round(probe_auc(torch.cat([p, d], -1), y, train), 3),
            }
        )
    )


if __name__ == "__main__":
    main()
