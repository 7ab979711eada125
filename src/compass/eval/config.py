"""The closed-loop evaluation budget, torch-free (presets read it without the simulator)."""

from __future__ import annotations

from dataclasses import dataclass

from compass.sim.scenes import EVAL_FAMILIES, HELD_OUT_FAMILIES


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
    route: str = "planned"
    """The default task's route (``SimCfg.route``): A* on the building's map."""
    straight_trials: int | None = None
    """Trials per cell of the paper's straight-route task, run for every model on ``scenes``
    as the comparison with the paper's Table 1 (None: ``trials``; 0: skip it)."""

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
        """Trials per cell of the paper's straight-route task (0: it is skipped)."""
        return self.trials if self.straight_trials is None else self.straight_trials
