"""The closed-loop evaluation budget, torch-free (presets read it without the simulator)."""

from __future__ import annotations

from dataclasses import dataclass

from compass.sim.scenes import EVAL_FAMILIES, HELD_OUT_FAMILIES
from compass.sim.simcfg import route_error

REFERENCES = ("teacher", "follower")
"""Reference rows (``EvalCfg.references``): the privileged teacher and the blind route follower."""


@dataclass(frozen=True)
class EvalCfg:
    """Closed-loop evaluation budget."""

    trials: int = 64
    num_envs: int = 16
    scenes: tuple[str, ...] = EVAL_FAMILIES
    held_out_scenes: tuple[str, ...] = HELD_OUT_FAMILIES
    """Scene families never trained on, reported beside (not in) the mean SR."""
    held_out_trials: int | None = None
    """Trials per held-out cell (None: ``trials``); its long episodes make it the costly column."""
    embodiments: tuple[str, ...] = ("carter", "h1", "g1", "spot", "digit")
    seed: int = 1000
    """Evaluation seed, distinct from every training seed."""
    pool_size: int = 8
    """Scene instances per evaluation (each env draws its tasks from one of them)."""
    episode_length: int | None = None
    """Time-out in control steps (None: the simulator's 256 steps = 25.6 s)."""
    route: str | None = None
    """The default task's route kind (``SimCfg.route``); None: each model's own (the one it
    was trained on, ``LoadedPolicy.route``; ``replanned`` for the teacher and follower)."""
    collision_check: bool = False
    """Every row driven behind the simulator's collision check (``SimCfg.collision_check``:
    Nav2's collision detection on what the route is planned on); the presets' default task."""
    recovery: bool = False
    """With ``collision_check``: also Nav2's progress checker and backing-up recovery
    (``SimCfg.recovery``); not the presets' task."""
    straight_trials: int | None = None
    """Trials per cell of each comparison task (``comparison_routes``) on ``scenes``
    (None: ``trials``; 0: skip them)."""
    comparison_routes: tuple[str, ...] = ("planned", "oracle", "straight")
    """Comparison route kinds run for every model beside the default task: the fixed map
    route, the true map's (an upper bound: a default above it means a leak) and the paper's
    straight line (its Table 1)."""
    references: tuple[str, ...] = REFERENCES
    """Reference rows on every trained robot, default and comparison tasks: the privileged
    teacher and the blind route follower (pure pursuit on the policy's route, no camera)."""
    reference_trials: int | None = None
    """Trials per default-task cell of a reference row on ``scenes`` (None: ``trials``)."""

    def trials_for(self, scene: str) -> int:
        """Trials per cell of ``scene``: ``held_out_trials`` for a held-out family if set."""
        if scene in self.held_out_scenes and self.held_out_trials:
            return self.held_out_trials
        return self.trials

    @property
    def all_scenes(self) -> list[str]:
        """The families evaluated on the default task: ``scenes`` then ``held_out_scenes``."""
        return [*self.scenes, *self.held_out_scenes]

    @property
    def straight_trials_per_cell(self) -> int:
        """Trials per cell of each comparison task (0: they are skipped)."""
        return self.trials if self.straight_trials is None else self.straight_trials

    def __post_init__(self) -> None:
        for kind in (*self.comparison_routes, *([self.route] if self.route else [])):
            if (why := route_error(kind, "eval route kind")) is not None:
                raise ValueError(why)
        unknown = sorted(set(self.references) - set(REFERENCES))
        if unknown:
            raise ValueError(f"eval references: 'teacher' or 'follower', got '{unknown[0]}'")


TASK_DRAW = "per-env-streams"
"""Each env draws its tasks from its own stream and counts its own share of the trials, so trial
``k * n + i`` of a cell is the same task for every policy evaluated with the same seed and envs."""
