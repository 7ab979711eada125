"""Presets: the budgets of each stage for ``quick`` (CI smoke), ``standard`` and ``paper``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from compass.config import ConfigError
from compass.data.config import RecordCfg, SpecialistRecordCfg
from compass.eval.config import EvalCfg
from compass.sim.simcfg import CameraCfg
from compass.train.config import DistillCfg, EstimatorCfg, ILCfg, ResidualPPOCfg

BODY_POLICIES = ("specialists", "shared")
"""``ZeroShotCfg.body_policy`` values."""


@dataclass(frozen=True)
class ZeroShotCfg:
    """The opt-in zero-shot stage (``compass pipeline --zero-shot``, ``pipeline/zero_shot.py``).

    Random bodies (``compass.sim.bodies``) each get a residual specialist and a recorded
    dataset; for every robot of ``PipelineCfg.rl_embodiments`` and digit, and every count of
    ``bodies``, a generalist is distilled without that robot (the shipped robots' datasets
    but its own, plus the first ``n`` bodies') and evaluated on it.
    """

    bodies: tuple[int, ...] = (0, 4, 8, 16)
    """Body counts of the scaling curve; the largest is how many bodies are sampled and trained."""
    kinds: tuple[str, ...] = ("wheeled", "humanoid", "quadruped")
    seed: int = 0
    min_distance: float = 0.3
    """No body is drawn within this ``body_distance`` of a shipped robot (no near twin of a left-out one)."""
    iterations: int | None = 30
    """PPO iterations per body's specialist (None: ``PipelineCfg.rl.iterations``)."""
    trials: int = 32
    """Trials per family in each left-out robot's evaluation."""
    scenes: tuple[str, ...] | None = None
    """Families of that evaluation (None: ``EvalCfg.scenes``, the four main ones)."""
    seeds: tuple[int, ...] = (0, 1, 2)
    """Distillation seeds of each left-out generalist on the largest body count, whose mean SR
    the goals are judged on (one seed's verdict moved by up to 39 points on Carter); the other
    counts, the curve's, use the first. The stage's generalists take these, not
    ``DistillCfg.seed``; a seed other than 0 names its folder and result (``_s<seed>``)."""
    embedding_noise: float = 0.05
    """``DistillCfg.embedding_noise`` of the stage's physical-e generalists (one-hot: none).
    0.05 lifted Carter's leave-one-out generalist from 63.8 to 72.9 % (3-seed means, same data
    and batches; README, "Zero-shot"). Folder names do not carry it: give a run with another
    value its own ``--root``."""

    body_policy: str = "shared"
    """What drives the random bodies for their datasets: ``shared``, one residual policy
    trained across all the bodies with their physical embedding as input
    (``ResidualPPOCfg.bodies``; ``shared_iterations`` in all), recorded on each body; or
    ``specialists``, one residual specialist per body (``iterations`` each). A root keeps the
    one it was run with. Shared is the default since the 2026-12-18 session (README, Stage 3,
    "One residual policy shared by the bodies"): on the same 16 bodies its recorded episodes
    succeed as often (69.8 against 69.0 %) on half the env steps, and the H1 generalist
    distilled from them gained 6.5 points (3-seed mean, G1 lost 4.2, the mean +1.1)."""
    shared_iterations: int = 240
    """PPO iterations of the ``shared`` policy. At standard (64 envs, 16 bodies: 4 envs each) 240
    is half the env steps of 16 specialists of 30 iterations, in about the same wall time
    (one process instead of two). 480 recorded 3.8 points worse on the same bodies and lost
    H1's gain (README, "Twice the shared policy's PPO")."""

    estimated: bool = True
    """Also evaluate each left-out physical-e generalist of the largest count (every seed) on
    the body estimator's running estimate of its robot's dynamic fields (``ESTIMATED``) instead
    of the declared ones (``compass.eval.cells.Cell.estimator``), paired with the declared cell
    in ``table.md``."""
    estimator: EstimatorCfg = field(default_factory=EstimatorCfg)
    """The body estimator those cells use, trained once into ``zero_shot/estimator``."""

    def __post_init__(self) -> None:
        if self.body_policy not in BODY_POLICIES:
            raise ConfigError(
                f"zero_shot.body_policy: one of {', '.join(BODY_POLICIES)}, got '{self.body_policy}'"
            )
        if self.shared_iterations < 1:
            raise ConfigError(f"zero_shot.shared_iterations: need >= 1, got {self.shared_iterations}")
        if not self.bodies or min(self.bodies) < 0:
            raise ConfigError(f"zero_shot.bodies: need counts >= 0, got {list(self.bodies)}")
        if not self.seeds or min(self.seeds) < 0 or len(set(self.seeds)) != len(self.seeds):
            raise ConfigError(f"zero_shot.seeds: need distinct seeds >= 0, got {list(self.seeds)}")
        if self.iterations is not None and self.iterations < 1:
            raise ConfigError(f"zero_shot.iterations: need >= 1, got {self.iterations}")
        if self.trials < 1:
            raise ConfigError(f"zero_shot.trials: need >= 1, got {self.trials}")
        if not self.embedding_noise >= 0.0:
            raise ConfigError(f"zero_shot.embedding_noise: need >= 0, got {self.embedding_noise}")


@dataclass(frozen=True)
class PipelineCfg:
    """Every stage's config for one preset."""

    name: str
    record: RecordCfg = field(default_factory=RecordCfg)
    il: ILCfg = field(default_factory=ILCfg)
    rl: ResidualPPOCfg = field(default_factory=ResidualPPOCfg)
    rl_embodiments: tuple[str, ...] = ("carter", "h1", "g1", "spot")
    """Robots that get a residual specialist (digit is held out)."""
    record_specialists: SpecialistRecordCfg = field(default_factory=SpecialistRecordCfg)
    distill: DistillCfg = field(default_factory=DistillCfg)
    eval: EvalCfg = field(default_factory=EvalCfg)
    videos: tuple[tuple[str, str], ...] = (
        ("specialist", "h1"),
        ("generalist-physical", "g1"),
        ("generalist-physical", "digit"),
    )
    """(model, robot) pairs that get a benchmark video (camera view + top-down map)."""
    video_scene: str = "warehouse_multi_rack"
    video_steps: int = 300
    ablations: bool = False
    """Also run the paper's Table 2-3 ablations (``compass pipeline --ablations``; 28 min on standard, 2 cores)."""
    ablation_robot: str = "h1"
    rl_ablations: tuple[str, ...] = ("curriculum", "depth_critic", "warehouse_only")
    """Which Table 2 switches the ablations stage trains (see ``RL_ABLATIONS``)."""
    distill_ablations: tuple[str, ...] = ("mse", "good")
    """Which Table 3 switches it distils (see ``DISTILL_ABLATIONS``)."""
    zero_shot: bool = False
    """Also run the leave-one-out generalists on random bodies (``compass pipeline --zero-shot``)."""
    zero_shot_cfg: ZeroShotCfg = field(default_factory=ZeroShotCfg)

    @property
    def camera(self) -> CameraCfg:
        """The camera the base is trained with; every evaluation, recording and video uses it."""
        return CameraCfg(self.il.model.image_height, self.il.model.image_width)


RL_ABLATIONS: dict[str, dict[str, Any]] = {
    "curriculum": {"curriculum": True},
    "depth_critic": {"depth_critic": True},
    "warehouse_only": {"scene": "warehouse_mix"},
}
"""The paper's Table 2 switches (``ResidualPPOCfg`` fields), each against the default specialist."""
DISTILL_ABLATIONS: dict[str, dict[str, Any]] = {"mse": {"loss": "mse"}, "good": {"data": "good"}}
"""The paper's Table 3 switches (``DistillCfg`` fields), each against the default KL / all-data generalist."""
DISTILL_ABLATION_LABELS = {"mse": "MSE on the mean, all data", "good": "KL, successful episodes only"}
"""How the ablation table names each Table 3 switch."""


PRESETS: dict[str, PipelineCfg] = {
    "quick": PipelineCfg(
        name="quick",
        record=RecordCfg(episodes=24, num_envs=8, pool_size=2, shards=2),
        il=ILCfg(steps=40, batch_size=8, seq_len=4, eval_every=20, checkpoint_every=20),
        rl=ResidualPPOCfg(num_envs=8, pool_size=2, steps_per_env=16, iterations=3, checkpoint_every=1),
        eval=EvalCfg(
            trials=4,
            num_envs=4,
            embodiments=("carter", "h1"),
            pool_size=2,
            episode_length=32,
            collision_check=True,
        ),
        rl_embodiments=("h1",),
        videos=(("generalist-physical", "h1"),),
        video_steps=12,
        record_specialists=SpecialistRecordCfg(episodes=4, num_envs=4, pool_size=2),
        distill=DistillCfg(steps=50, batch_size=64),
        distill_ablations=("mse",),  # its 40-step base never reaches a goal: no data for "good"
        zero_shot_cfg=ZeroShotCfg(
            bodies=(0, 1),
            iterations=1,
            shared_iterations=2,
            trials=2,
            scenes=("office",),
            seeds=(0, 1),
            estimator=EstimatorCfg(bodies=6, drives=4, steps=20, hidden=(32,)),
        ),
    ),
    "standard": PipelineCfg(
        name="standard",
        record=RecordCfg(episodes=1150, num_envs=32, pool_size=16, shards=2),
        il=ILCfg(steps=3600, batch_size=16, seq_len=8, eval_every=300, checkpoint_every=300),
        rl=ResidualPPOCfg(
            num_envs=64, pool_size=64, steps_per_env=32, iterations=120, checkpoint_every=10, entropy_coef=0.0
        ),
        # entropy 0 (the authors use 0.01): at 0.01 Carter's specialist ended 4.7 points below its
        # base, at 0 it ended 4.5 above (69.5 vs 78.7 % mean SR, one standard run each, README Stage 2).
        # 64 scene instances, not 16: H1 67.2 -> 70.7, G1 70.3 -> 70.9 (one seed each, README);
        # 120 iterations, not 150: the pipeline has to fit 60 min; on the same base and tasks 150 gave
        # H1 +2.3 +- 2.4 and G1 +3.3 +- 2.5 points (paired, within noise; README, the late runs)
        record_specialists=SpecialistRecordCfg(episodes=256, num_envs=32, pool_size=16),
        distill=DistillCfg(steps=4000),
        eval=EvalCfg(
            trials=128,
            num_envs=32,
            held_out_trials=64,
            straight_trials=32,
            reference_trials=64,
            collision_check=True,
        ),
        # the collision check on every row (Nav2's collision detection): the H1 specialist, not
        # retrained, 81.6 -> 86.3 % mean SR, office 62.5 -> 76.6 %, office collisions 37 -> 9 %;
        # specialists trained behind it did no better (docs/experiments.md)
        # each comparison route kind (planned, oracle, straight) at 32 trials a cell: the straight one
        # alone was 26.5 % of the evaluation's time at 64; the teacher and follower rows at 64
    ),
    "paper": PipelineCfg(
        name="paper",
        record=RecordCfg(episodes=3000, num_envs=32, pool_size=32, shards=8),
        il=ILCfg(steps=20000, batch_size=32, seq_len=8, eval_every=1000, checkpoint_every=1000),
        rl=ResidualPPOCfg(num_envs=128, pool_size=32, steps_per_env=32, iterations=1000, checkpoint_every=25),
        record_specialists=SpecialistRecordCfg(episodes=1024, num_envs=64, pool_size=32),
        distill=DistillCfg(steps=20000),
        eval=EvalCfg(trials=640, num_envs=64, collision_check=True),
    ),
}


DEFAULT_PRESET = "standard"
"""The preset ``compass pipeline``, ``make pipeline`` and the benchmark scripts use unless told."""


def get_preset(name: str) -> PipelineCfg:
    """The named preset."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset '{name}' (known: {', '.join(PRESETS)})")
    return PRESETS[name]
