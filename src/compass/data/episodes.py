"""Episodes of a batched rollout, and their HDF5 files (demonstrations, specialist data).

``EpisodeBuffers`` keeps each env's step rows until its episode ends and ``stack_episode``
turns them into one episode's arrays. ``EpisodeWriter`` appends whole episodes to a file:
rows are control steps, and the ``frames`` / ``episodes`` attributes are bumped last, so a
killed writer leaves a file whose complete episodes are intact (the partly written tail is
cut off on the next open).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

SCHEMA_VERSION = 1


class DatasetError(ValueError):
    """A dataset file is missing, truncated or has the wrong schema."""


Fields = dict[str, tuple[tuple[int, ...], type]]


class EpisodeBuffers:
    """Each env's step rows of a batched rollout, until its episode ends."""

    def __init__(self, num_envs: int):
        self._steps: list[list[dict[str, np.ndarray]]] = [[] for _ in range(num_envs)]

    def append(self, step: Mapping[str, np.ndarray]) -> None:
        """Add one batched step: row ``i`` of each (N, ...) array goes to env ``i`` (copied)."""
        for i, rows in enumerate(self._steps):
            rows.append({k: v[i].copy() for k, v in step.items()})

    def pop(self, env: int) -> list[dict[str, np.ndarray]]:
        """Env ``env``'s rows so far (its episode, when it has just ended); its buffer starts again."""
        rows, self._steps[env] = self._steps[env], []
        return rows

    def ended(self, done: np.ndarray | Any) -> list[tuple[int, list[dict[str, np.ndarray]]]]:
        """(env, its episode's rows) for each env whose episode just ended (``done`` (N,) true).

        The rollout loop of every recorder: ``append`` the step, then take the ended episodes
        (all popped here, so a caller that stops early loses none to the next episode).
        """
        return [(i, self.pop(i)) for i in np.flatnonzero(np.asarray(done)).tolist()]


def stack_episode(rows: list[dict[str, np.ndarray]], index: int, **per_episode: Any) -> dict[str, np.ndarray]:
    """One episode's rows as (T, ...) arrays, plus markers and per-episode values.

    Adds ``episode`` (= ``index``), ``first`` and ``done`` (its first and last step) and each
    ``per_episode`` value repeated on every step; a writer stores only its schema's fields.
    """
    episode = {k: np.stack([r[k] for r in rows]) for k in rows[0]}
    t = len(rows)
    episode["episode"] = np.full(t, index, np.int32)
    episode["first"] = np.arange(t) == 0
    episode["done"] = np.arange(t) == t - 1
    for key, value in per_episode.items():
        episode[key] = np.full(t, value)
    return episode


class EpisodeWriter:
    """Appends whole episodes to an HDF5 file, keeping the attributes consistent."""

    def __init__(self, path: Path, fields: Fields, attrs: dict[str, Any], config_hash: str):
        self.path = path
        self.fields = fields
        fresh = not path.exists()
        try:
            self.file = h5py.File(path, "a")
        except OSError as err:
            raise DatasetError(
                f"{path}: cannot resume, not a readable HDF5 file (truncated or corrupt?); "
                "use a new --out or --force"
            ) from err
        if fresh:
            for name, (shape, dtype) in fields.items():
                image = len(shape) >= 2
                self.file.create_dataset(
                    name,
                    shape=(0, *shape),
                    maxshape=(None, *shape),
                    dtype=dtype,
                    chunks=(64 if image else 4096, *shape),
                    compression="gzip" if image else None,
                    compression_opts=1 if image else None,
                )
            a = self.file.attrs
            a["schema_version"] = SCHEMA_VERSION
            for key, value in attrs.items():
                a[key] = value
            a["config_hash"] = config_hash
            a["episodes"], a["frames"] = 0, 0
        else:
            found = self.file.attrs.get("config_hash")
            if found is not None and found != config_hash:
                self.file.close()
                raise DatasetError(f"{path}: recorded with a different config; use a new --out or --force")
            bad = [n for n, (shape, dtype) in fields.items() if not _matches(self.file.get(n), shape, dtype)]
            if found is None or bad or "frames" not in self.file.attrs:
                self.file.close()
                raise DatasetError(
                    f"{path}: cannot resume, not a compass dataset of this kind"
                    f"{f' (field {bad[0]!r} missing or of another shape)' if bad else ''}; use a new --out or --force"
                )
            frames = int(self.file.attrs["frames"])
            for name in self.fields:
                if self.file[name].shape[0] != frames:
                    self.file[name].resize(frames, axis=0)

    @property
    def episodes(self) -> int:
        """Complete episodes in the file."""
        return int(self.file.attrs["episodes"])

    def append(self, episode: dict[str, np.ndarray]) -> None:
        """Write one episode and bump the counters (the counters are written last)."""
        n = len(next(iter(episode.values())))
        start = int(self.file.attrs["frames"])
        for name in self.fields:
            ds = self.file[name]
            ds.resize(start + n, axis=0)
            ds[start:] = episode[name]
        self.file.attrs["frames"] = start + n
        self.file.attrs["episodes"] = self.episodes + 1
        self.file.flush()

    def close(self) -> None:
        """Close the file."""
        self.file.close()


def _matches(ds: Any, shape: tuple[int, ...], dtype: type) -> bool:
    """Whether ``ds`` is an HDF5 dataset of rows of ``shape`` and ``dtype``."""
    return isinstance(ds, h5py.Dataset) and ds.shape[1:] == shape and ds.dtype == np.dtype(dtype)


def read_validated(
    path: Path, spec: Fields, names: tuple[str, ...] | None
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read ``names`` (default all of ``spec``) after checking schema, shapes and dtypes."""
    if not path.is_file():
        raise DatasetError(f"{path}: file not found")
    try:
        f = h5py.File(path, "r")
    except OSError as err:
        raise DatasetError(f"{path}: not a readable HDF5 file (truncated or corrupt?): {err}") from err
    with f:
        attrs = dict(f.attrs)
        if attrs.get("schema_version") != SCHEMA_VERSION:
            raise DatasetError(
                f"{path}: schema_version {attrs.get('schema_version')!r}, expected {SCHEMA_VERSION}"
            )
        for key in ("frames", "episodes", "config"):
            if key not in attrs:
                raise DatasetError(f"{path}: missing attribute '{key}'")
        frames = int(attrs["frames"])
        out = {}
        for name in names or tuple(spec):
            if name not in spec:
                raise DatasetError(f"{path}: unknown field '{name}'")
            if name not in f:
                raise DatasetError(f"{path}: missing dataset '{name}'")
            ds = f[name]
            shape, dtype = spec[name]
            if ds.shape[1:] != shape or ds.dtype != np.dtype(dtype):
                raise DatasetError(
                    f"{path}: dataset '{name}' is {ds.dtype}{list(ds.shape[1:])}, expected {np.dtype(dtype)}{list(shape)}"
                )
            if ds.shape[0] < frames:
                raise DatasetError(
                    f"{path}: dataset '{name}' has {ds.shape[0]} rows, attributes say {frames}"
                )
            try:
                out[name] = ds[:frames]
            except OSError as err:
                raise DatasetError(
                    f"{path}: dataset '{name}' is unreadable (truncated file?): {err}"
                ) from err
    return out, attrs
