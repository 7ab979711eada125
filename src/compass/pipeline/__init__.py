"""``compass pipeline``: the COMPASS workflow end to end with stage checkpoints.

Stages run in order; each writes its outputs under ``runs/<preset>/`` and is skipped on a
rerun when its outputs are complete. A killed stage resumes (recording continues the
dataset, training continues from its last checkpoint). ``force`` redoes one stage (later
stages keep their outputs; force them too if they should follow).
"""

from compass.pipeline.runner import run_benchmark, run_pipeline, stage_names

__all__ = ["run_benchmark", "run_pipeline", "stage_names"]
