"""A run folder becomes a policy: one home for loading, composing and stepping trained models.

Layers, each importing only those before it (the import-linter contracts in pyproject.toml,
checked by ``make lint``)::

    interface <- sim <- teacher <- models <- policies | runtime <- eval | export <- data
        <- train <- presets <- pipeline <- cli

- ``runs``: run-folder IO (safetensors weights + JSON metadata, written atomically);
- ``compose``: the residual input p_hat = [p_t, goal heading] and base + residual, used by
  training, closed-loop policies and the ONNX steps alike;
- ``loading``: ``load(run_dir)`` for any kind (base, specialist, generalist) from its
  checkpoint metadata alone: no training config class and no simulator;
- ``closed_loop``: the ``Policy`` protocol and the policies evaluation, recording, ``play``
  and videos run (base, specialist, generalist, teacher);
- ``steps``: the same policies as ONNX-exportable one-step modules with explicit state.
"""
