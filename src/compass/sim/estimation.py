"""What a body estimator reads and what it fills in, without PyTorch (the runtime shares it).

A robot file may leave its locomotion out; the defaults then say "tracks perfectly, no lag",
and a physical-embedding generalist reads the robot that way. The body estimator
(``compass.models.body_estimator``) infers the embedding's dynamic features (``ESTIMATED``)
from the last ``HISTORY`` control steps of commanded and executed body velocity.
``OnlineEstimate`` keeps that history for each robot of a batch, averages the estimator's
readings since the robot started, and puts the average into the embedding in place of the
features whose fields the file leaves out (``unstated``). The evaluation
(``compass.policies.closed_loop.GeneralistPolicy``) and the runtime (``Navigator``) both
drive it, so a robot gets the same embedding in both.

    online = OnlineEstimate(declared_embedding, fields=unstated("my_bot.yaml"), num=1)
    ready = online.push(command, velocity)              # each step: the command sent before, the velocity now
    online.add(estimator(online.windows(ready)), ready)  # the estimator's readings of the full windows
    embedding = online.embedding()
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from compass.config import load_yaml
from compass.sim.bodies import FEATURE_HI, FEATURE_LO, FEATURES, PARAMETER_FIELDS
from compass.sim.embodiments import stated

ESTIMATED = ("vx_max", "vy_max", "wz_max", "lag_tau", "accel_limit", "command_delay_steps", "tracking_noise")
"""The physical features a body estimator predicts: those a body's velocity response shows."""
INDEX = [FEATURES.index(f) for f in ESTIMATED]
"""Each ``ESTIMATED`` feature's position in the physical embedding."""
HISTORY = 30
"""Control steps (0.1 s each) of commanded and executed velocity an estimator reads."""


def unstated(robot: str | Path) -> tuple[str, ...]:
    """The ``ESTIMATED`` features whose fields a robot's file leaves out (a built-in robot: none).

    ``robot`` is a YAML path or a built-in name; the shipped robots state every field.
    """
    text = str(robot)
    if not (text.endswith((".yaml", ".yml")) or Path(text).is_file()):
        return ()
    data = load_yaml(text)
    return tuple(f for f in ESTIMATED if not stated(data, PARAMETER_FIELDS[f]))


def in_units(features: np.ndarray | Sequence[float]) -> dict[str, float]:
    """Normalised ``ESTIMATED`` features (len(ESTIMATED),) -> each field in its own units."""
    lo, hi = FEATURE_LO[INDEX], FEATURE_HI[INDEX]
    raw = lo + np.asarray(features, dtype=np.float64) * (hi - lo)
    return {f: float(v) for f, v in zip(ESTIMATED, raw, strict=True)}


def check_fields(fields: Sequence[str]) -> tuple[str, ...]:
    """``fields`` as a tuple, refused in one line if one is not an ``ESTIMATED`` feature."""
    bad = [f for f in fields if f not in ESTIMATED]
    if bad:
        raise ValueError(
            f"cannot estimate {', '.join(bad)} (the body estimator gives {', '.join(ESTIMATED)})"
        )
    return tuple(fields)


class OnlineEstimate:
    """Per robot of a batch: the velocity history, the mean estimate, and the embedding with it.

    The history restarts with each episode (``restart``: the robot was moved); the mean of the
    readings does not, as the body is the same. Until a robot has a reading its embedding is
    the declared one.
    """

    def __init__(self, embedding: np.ndarray | Sequence[float], fields: Sequence[str], num: int = 1):
        declared = np.asarray(embedding, dtype=np.float32)
        if declared.shape[-1] != len(FEATURES):
            raise ValueError(f"a physical embedding has {len(FEATURES)} features, got shape {declared.shape}")
        self.declared = np.broadcast_to(declared.reshape(-1, len(FEATURES)), (num, len(FEATURES))).copy()
        self.fields = check_fields(fields)
        self.columns = [FEATURES.index(f) for f in self.fields]
        self.picks = [ESTIMATED.index(f) for f in self.fields]
        self.history = np.zeros((num, HISTORY, 6), dtype=np.float32)
        self.filled = np.zeros(num, dtype=np.int64)
        self.total = np.zeros((num, len(ESTIMATED)), dtype=np.float64)
        self.count = np.zeros(num, dtype=np.int64)

    def _rows(self, ids: np.ndarray | None) -> np.ndarray:
        return np.arange(len(self.filled)) if ids is None else np.asarray(ids, dtype=np.int64)

    def restart(self, mask: np.ndarray) -> None:
        """Empty the history of the robots in ``mask`` (their readings so far stay)."""
        self.filled[np.asarray(mask, dtype=bool)] = 0

    def push(self, command: np.ndarray, velocity: np.ndarray, ids: np.ndarray | None = None) -> np.ndarray:
        """Append one step (M, 3) + (M, 3) for rows ``ids``; returns those rows whose window is full.

        ``command`` is what was sent at the previous step, ``velocity`` the body velocity now.
        """
        rows = self._rows(ids)
        if not self.fields:
            return rows[:0]
        step = np.concatenate([np.asarray(command, np.float32), np.asarray(velocity, np.float32)], axis=1)
        self.history[rows] = np.concatenate([self.history[rows, 1:], step[:, None]], axis=1)
        self.filled[rows] += 1
        return rows[self.filled[rows] >= HISTORY]

    def windows(self, rows: np.ndarray) -> np.ndarray:
        """(K, HISTORY, 6) the full windows of ``rows`` (``push``'s return), oldest step first."""
        return self.history[rows]

    def add(self, readings: np.ndarray, rows: np.ndarray) -> None:
        """The estimator's readings (K, len(ESTIMATED)) of ``rows``' windows, in [0, 1] units."""
        if len(rows):
            self.total[rows] += np.clip(np.asarray(readings, dtype=np.float64), 0.0, 1.0)
            self.count[rows] += 1

    def estimate(self) -> np.ndarray:
        """(num, len(ESTIMATED)) the mean reading of each robot (NaN before its first)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.count[:, None] > 0, self.total / self.count[:, None], np.nan)

    def embedding(self, ids: np.ndarray | None = None) -> np.ndarray:
        """(M, features) the declared embedding of rows ``ids`` with the estimated fields filled in."""
        rows = self._rows(ids)
        out = self.declared[rows].copy()
        if self.fields:
            seen = self.count[rows] > 0
            mean = self.total[rows][:, self.picks] / np.maximum(self.count[rows], 1)[:, None]
            cols = out[:, self.columns]
            out[:, self.columns] = np.where(seen[:, None], mean, cols).astype(np.float32)
        return out


def mean_reading(estimates: Sequence[OnlineEstimate]) -> tuple[int, dict[str, float]]:
    """How many robots of ``estimates`` have a reading, and the mean of their estimates in units.

    Only the fields the estimates fill in; (0, {}) when no robot has driven a full window.
    """
    rows = [e.estimate() for e in estimates]
    readings = np.concatenate(rows) if rows else np.zeros((0, len(ESTIMATED)))
    seen = readings[~np.isnan(readings).any(axis=1)]
    if not len(seen):
        return 0, {}
    units = in_units(seen.mean(axis=0))
    return len(seen), {f: units[f] for f in estimates[0].fields}
