"""The training stages' configs (imitation, residual PPO, distillation, body estimator), torch-free.

Presets and the CLI read them without importing torch, rsl_rl or TensorBoard; the trainers
in ``il``, ``residual_rl``, ``distill`` and ``body_estimator`` take them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

from compass.models.config import WorldModelCfg, check_condition
from compass.sim.simcfg import MAP_ROUTES, SHARED_EMBODIMENT, CameraCfg, RouteKind, SimCfg, body_split_error


@dataclass(frozen=True)
class ILCfg:
    """Imitation-learning run."""

    steps: int = 3000
    batch_size: int = 16
    seq_len: int = 8
    lr: float = 5e-4
    weight_decay: float = 0.01
    grad_clip: float = 5.0
    warmup_fraction: float = 0.05
    val_fraction: float = 0.1
    eval_every: int = 250
    checkpoint_every: int = 500
    action_weight: float = 10.0
    path_weight: float = 5.0
    kl_weight: float = 0.001
    kl_alpha: float = 0.75
    semantic_weight: float = 2.0
    semantic_class_weights: tuple[float, ...] = (1.0, 1.0, 2.0, 3.0, 3.0, 5.0, 3.0, 5.0)
    semantic_steps: int = 2
    """Decode semantics at this many steps of each sequence (evenly spaced, last included)."""
    seed: int = 0
    model: WorldModelCfg = field(default_factory=WorldModelCfg)


def _rl_rewards() -> dict[str, float]:
    """The simulator's terms plus the authors' distance cost (-0.1 per metre per 0.1 s step).

    With ``progress`` alone a time-out costs nothing while a collision costs 100, so PPO
    learned to stop short of the goal near obstacles (Carter's specialist timed out up to
    42 % of its trials); the distance term charges every step spent away from the goal.
    """
    return {"progress": 10.0, "distance": -0.1, "goal_reached": 200.0, "collision": -100.0, "fall": -100.0}


@dataclass(frozen=True)
class ResidualPPOCfg:
    """Residual RL for one embodiment (PPO defaults from the COMPASS authors)."""

    embodiment: str = "h1"
    scene: str = "training_mix"
    """Scene subset: a family name (e.g. ``warehouse_multi_rack`` for warehouse-only)."""
    num_envs: int = 64
    pool_size: int = 16
    steps_per_env: int = 32
    iterations: int = 200
    checkpoint_every: int = 25
    residual: bool = True
    """False: RL from scratch (same trainer and latent state, no base action)."""
    depth_critic: bool = False
    depth_critic_pool: int = 4
    """The depth critic's CNN sees the depth image min-pooled by this factor (1: full size)."""
    depth_actor_pool: int = 0
    """0: the residual actor sees p_hat only (the paper's). k >= 1: it also sees the log depth
    image min-pooled k x (``compass.models.residual.depth_scan``; 4: 16 x 24 for a 64 x 96
    camera), so running the specialist then needs a depth image as well as the RGB one."""
    scan_actor: bool = False
    """The residual actor also sees the costmap scan: metres to the nearest cell the replanning
    route's costmap holds occupied along 16 beams round the robot, up to 1.5 m
    (``compass.sim.env.NavVecEnv.costmap_scan``): side awareness from the map the route is
    planned on. Needs the ``replanned`` route; such a specialist is neither recorded for
    distillation nor exported."""
    collision_check: bool = False
    """Train with the simulator's collision check on (``SimCfg.collision_check``): each command
    is checked on the replanning route's costmap before the robot gets it."""
    follower_actor: bool = False
    """The residual actor also sees the blind route follower's command on the same route
    (``compass.policies.compose.FollowerUse``: regulated pure pursuit, in units of the
    robot's limits), so it can lean on the route where the camera misleads it. Such a
    specialist is neither recorded for distillation nor exported."""
    follower_base: bool = False
    """The residual refines the blind route follower's command instead of the base's (the
    world model still gives p_hat): it starts where the follower is, so what PPO adds is what
    the camera adds over the route. A diagnostic of whether the imitated base's behaviour caps
    the specialist; such a specialist is neither recorded nor exported."""
    goal_distance: tuple[float, float] = (2.0, 5.0)
    """Start-to-goal distance range, metres (the evaluation task's 2-5 m)."""
    curriculum: bool = False
    """Goal-distance curriculum: the maximum goal distance grows from min + 0.5 m to max."""
    curriculum_iterations: int = 100
    route: RouteKind = "replanned"
    """The route the base and residual see in training (``SimCfg.route``): the default task's
    route replanned on the building's map plus what the robot has sensed, the fixed map
    route (``planned``), the true map's, or the paper's straight line. The run's checkpoints
    record it, and evaluation and recording use it by default."""
    blocked_share: float | None = 0.5
    """With a map route (``replanned``, ``planned``): share of training episodes whose first map
    route runs into something the map misses (about a quarter as tasks come;
    ``SimCfg.blocked_share``), so PPO meets the part of the task the map does not solve more
    often. None: tasks as they come."""
    start_heading_spread: float | None = None
    """Easy starts: the robot starts facing the goal +- this (radians); None: uniform yaw."""
    init_std: float = 0.1
    scratch_init_std: float = 0.5
    """Initial std when learning from scratch (no base to refine, so more exploration)."""
    learning_rate: float = 1e-4
    schedule: Literal["adaptive", "fixed"] = "adaptive"
    """rsl_rl learning-rate schedule: adaptive (KL-targeted) or fixed."""
    desired_kl: float = 0.01
    clip_param: float = 0.2
    num_learning_epochs: int = 5
    num_mini_batches: int = 4
    gamma: float = 0.99
    lam: float = 0.95
    entropy_coef: float = 0.01
    max_grad_norm: float = 1.0
    reward_scale: float = 0.1
    """Rewards are multiplied by this for PPO (the env's goal bonus is 200)."""
    reward_weights: dict[str, float] | None = field(default_factory=_rl_rewards)
    """Reward terms and weights (None: the simulator's, ``SimCfg.reward_weights``). The default
    adds the authors' per-step distance cost to the simulator's terms (see ``_rl_rewards``); e.g.
    ``--set 'reward_weights={progress: 10, goal_reached: 200, collision: -100, fall: -100, proximity: -1}'``."""
    seed: int = 0
    bodies: tuple[str, ...] = ()
    """Empty: a specialist for ``embodiment``. Robot names or YAML paths: one residual policy
    shared by these bodies (``shared_by`` sets ``embodiment`` to ``shared``), its actor and critic also fed each
    row's physical embedding (``compass.models.generalist.physical_embedding``); the batch is a
    ``compass.sim.mix.BodyMix`` that gives each body ``num_envs / len(bodies)`` envs and
    ``pool_size / len(bodies)`` scene instances."""

    def __post_init__(self) -> None:
        if self.scan_actor and self.route != "replanned":
            raise ValueError(f"scan_actor needs route 'replanned' (its costmap), got route '{self.route}'")
        if self.depth_actor_pool < 0:
            raise ValueError(f"depth_actor_pool must be >= 0 (0: off), got {self.depth_actor_pool}")
        if self.bodies:
            if (why := body_split_error(self.num_envs, self.pool_size, len(self.bodies))) is not None:
                raise ValueError(f"bodies: {why}")
            if self.depth_actor_pool:
                raise ValueError("bodies: a policy shared by several bodies takes no depth_actor_pool")
            if self.follower_actor or self.follower_base:
                raise ValueError(
                    "bodies: a policy shared by several bodies takes no follower_actor or follower_base"
                )
        if self.follower_base and not self.residual:
            raise ValueError("follower_base needs residual=true (it is the base the residual refines)")

    @property
    def shared(self) -> bool:
        """Whether this run is one residual policy shared by several bodies (``bodies``)."""
        return bool(self.bodies)

    def shared_by(self, bodies: tuple[str, ...]) -> ResidualPPOCfg:
        """A copy for one policy shared by ``bodies``.

        Its batch is cut to a multiple of their number, with at least one env and one scene
        instance each.
        """
        k = len(bodies)
        return replace(
            self,
            embodiment=SHARED_EMBODIMENT,
            bodies=bodies,
            num_envs=k * max(1, self.num_envs // k),
            pool_size=max(k, self.pool_size),
        )

    def sim_cfg(self, camera: CameraCfg) -> SimCfg:
        """The simulator config of this run."""
        cfg = SimCfg(
            num_envs=self.num_envs,
            embodiment=self.embodiment,
            scene=self.scene,
            pool_size=self.pool_size,
            camera=camera,
            seed=self.seed,
            final_observation=False,
            start_heading_spread=self.start_heading_spread,
            goal_min_distance=self.goal_distance[0],
            goal_max_distance=self.goal_distance[1],
            route=self.route,
            blocked_share=self.blocked_share if self.route in MAP_ROUTES else None,
            scan=self.scan_actor,
            collision_check=self.collision_check,
        )
        if self.reward_weights is not None:
            cfg = replace(cfg, reward_weights=dict(self.reward_weights))
        return cfg


@dataclass(frozen=True)
class DistillCfg:
    """Distillation run."""

    embedding: str = "physical"
    loss: str = "kl"
    data: str = "all"
    """``all`` episodes, or ``good``: successful episodes only."""
    steps: int = 4000
    batch_size: int = 512
    lr: float = 1e-3
    hidden: tuple[int, ...] = (512, 256, 128)
    seed: int = 0
    exclude: tuple[str, ...] = ()
    """Robots whose datasets are left out (leave-one-out: a generalist that never saw them);
    a dataset's robot is its ``embodiment`` attribute, or that file's stem for a YAML robot."""
    embedding_noise: float = 0.0
    """Std of Gaussian noise added to each physical-embedding feature (normalised [0, 1] units)
    of every training row, so the generalist varies smoothly with e between the bodies it saw;
    0: none (the one-hot embedding takes none)."""
    condition: str = "input"
    """Where e enters the generalist (``compass.models.config.GeneralistCfg.condition``):
    ``input``, the first layer (the paper), or ``every`` layer."""

    def __post_init__(self) -> None:
        if self.embedding not in ("physical", "onehot"):
            raise ValueError(f"embedding must be 'physical' or 'onehot', got '{self.embedding}'")
        check_condition(self.condition)
        if not self.embedding_noise >= 0.0:
            raise ValueError(f"embedding_noise must be >= 0, got {self.embedding_noise}")
        if self.embedding_noise > 0.0 and self.embedding != "physical":
            raise ValueError("embedding_noise applies to the physical embedding only")
        if self.loss not in ("kl", "mse"):
            raise ValueError(f"loss must be 'kl' or 'mse', got '{self.loss}'")
        if self.data not in ("all", "good"):
            raise ValueError(f"data must be 'all' or 'good', got '{self.data}'")


@dataclass(frozen=True)
class EstimatorCfg:
    """What the body estimator (``compass.train.body_estimator``) is trained on and how."""

    bodies: int = 384
    """Random bodies (kinds in turn) it is trained on."""
    drives: int = 24
    """Random command sequences per body."""
    steps: int = 3000
    batch_size: int = 256
    lr: float = 1e-3
    hidden: tuple[int, ...] = (256, 256)
    seed: int = 0
    tracking_share: float = 0.5
    """Share of each body's drives that are tracking drives (smooth commands, as a policy
    sends), the rest calibration drives (``compass.train.body_estimator.drive``). On calibration
    drives alone (0) it reads a policy's own commands as no delay and twice the acceleration
    limit (``docs/experiments.md``)."""

    def __post_init__(self) -> None:
        if min(self.bodies, self.drives, self.steps, self.batch_size) < 1:
            raise ValueError("estimator: bodies, drives, steps and batch_size must be >= 1")
        if not 0.0 <= self.tracking_share <= 1.0:
            raise ValueError(f"estimator: tracking_share must be in [0, 1], got {self.tracking_share}")
