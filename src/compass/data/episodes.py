"""Episodes of a batched rollout, and their HDF5 datasets (demonstrations, specialist data).

``EpisodeBuffers`` keeps each env's step rows until its episode ends and ``stack_episode``
turns them into one episode's arrays. ``EpisodeWriter`` commits each episode as a file of its
own, written whole and renamed into place, so a kill at any moment loses at most the episode
in flight: committed data is never opened for writing again.

A dataset ``NAME.h5`` is a *head* file plus the folder ``NAME.h5.segments/``:

- the head holds the attributes (``schema_version``, the recording ``config`` and its hash,
  ``layout = "segments"``, ``segments`` = the folder's name, the fields' shapes) and, once the
  writer closed, virtual datasets over the segments, so ``h5py.File("NAME.h5")["rgb"]`` reads
  as one array. A copy of the head alone still reads (its ``segments`` names the folder), but
  does not resume;
- each segment ``000000.h5``, ``000001.h5``, ... holds one episode's rows, its
  ``config_hash`` and its episode number; ``.tmp-*`` files are episodes in flight (removed on
  the next open).

``read_validated`` reads the segments (the head's virtual datasets may be stale after a kill)
and still reads the single-file datasets of earlier versions. Damaged data (a segment that is
unreadable, missing or from another config; an unreadable chunk of a single file) is refused
in one line naming it and the way out; with ``salvage=True`` the intact episodes load and a
one-line warning says what was dropped. A resumed writer salvages: it keeps every intact
episode, sets the damaged ones aside and says so in one line.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

SCHEMA_VERSION = 1
LAYOUT = "segments"
"""The head's ``layout`` attribute; single-file datasets have none."""
SEGMENTS_SUFFIX = ".segments"
IMAGE_CHUNK_ROWS = 64


class DatasetError(ValueError):
    """A dataset file is missing, truncated or has the wrong schema."""


Fields = dict[str, tuple[tuple[int, ...], type]]


def segments_dir(path: Path) -> Path:
    """The folder of a dataset's committed episodes: ``NAME.h5.segments`` beside ``NAME.h5``."""
    return path.with_name(path.name + SEGMENTS_SUFFIX)


def remove_dataset(path: Path) -> None:
    """Delete a dataset: its head (or single file) and its segments folder."""
    path = Path(path)
    if segments_dir(path).is_dir():
        shutil.rmtree(segments_dir(path))
    path.unlink(missing_ok=True)


def warn(message: str) -> None:
    """One line on stderr (what a salvage dropped)."""
    print(f"warning: {message}", file=sys.stderr)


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


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fields_json(fields: Fields) -> str:
    return json.dumps({n: [list(shape), np.dtype(dtype).str] for n, (shape, dtype) in fields.items()})


def _write_file(
    path: Path, arrays: Mapping[str, np.ndarray], fields: Fields, attrs: Mapping[str, Any]
) -> None:
    """Write ``arrays`` (rows of ``fields``) and ``attrs`` to a new file ``path``, then fsync it."""
    with h5py.File(path, "w") as f:
        for name, (shape, dtype) in fields.items():
            data: np.ndarray = np.asarray(arrays[name], dtype)
            if data.shape[1:] != shape:
                raise ValueError(f"field '{name}': rows of shape {data.shape[1:]}, expected {shape}")
            image = len(shape) >= 2
            f.create_dataset(
                name,
                data=data,
                chunks=(max(1, min(IMAGE_CHUNK_ROWS, len(data))), *shape) if image else None,
                compression="gzip" if image else None,
                compression_opts=1 if image else None,
            )
        for key, value in attrs.items():
            f.attrs[key] = value
    _fsync(path)


class EpisodeWriter:
    """Commits whole episodes, each to a segment file of its own (see the module docstring).

    Opening an existing dataset resumes it: one of another config or schema is refused in one
    line; a single file of an earlier version is converted to segments, keeping its intact
    episodes; damaged segments are set aside (renamed ``*.bad``). ``warn`` gets one line
    saying what a salvage dropped.
    """

    def __init__(
        self,
        path: Path,
        fields: Fields,
        attrs: dict[str, Any],
        config_hash: str,
        warn: Callable[[str], None] = warn,
    ):
        self.path = Path(path)
        self.fields = fields
        self.config_hash = config_hash
        self.dir = segments_dir(self.path)
        self._attrs = {**attrs, "config_hash": config_hash}
        self._frames: list[int] = []
        for tmp in self.path.parent.glob(f".{self.path.name}.tmp-*"):  # a head write killed half-way
            tmp.unlink()
        if self.path.exists():
            found = _head_attrs(self.path, "cannot resume")
            if "config_hash" not in found or "schema_version" not in found:
                raise DatasetError(
                    f"{self.path}: cannot resume, not a compass dataset of this kind; use a new --out or --force"
                )
            if found.get("config_hash") != config_hash:
                raise DatasetError(
                    f"{self.path}: recorded with a different config; use a new --out or --force"
                )
            if found.get("layout") == LAYOUT:
                if found.get("segments", self.dir.name) != self.dir.name:
                    raise DatasetError(
                        f"{self.path}: cannot resume a copied head (its episodes are in "
                        f"{found['segments']}); use a new --out or --force"
                    )
                if found.get("fields") != _fields_json(fields):
                    raise DatasetError(
                        f"{self.path}: cannot resume, not a compass dataset of this kind "
                        "(its fields differ); use a new --out or --force"
                    )
                self._attrs = found
                self._resume(warn)
            else:
                self._convert(found, warn)
        else:
            if self.dir.exists():  # left by a writer killed before its head was in place
                shutil.rmtree(self.dir)
            self.dir.mkdir(parents=True)
            self._write_head()

    @property
    def episodes(self) -> int:
        """Complete episodes in the dataset."""
        return len(self._frames)

    def append(self, episode: dict[str, np.ndarray]) -> None:
        """Commit one episode: its segment is written whole, then renamed into place."""
        k = self.episodes
        tmp = self.dir / f".tmp-{os.getpid()}.h5"
        n = len(next(iter(episode.values())))
        _write_file(tmp, episode, self.fields, {"config_hash": self.config_hash, "episode": k, "frames": n})
        os.replace(tmp, self.dir / f"{k:06d}.h5")
        self._frames.append(n)

    def close(self) -> None:
        """Rewrite the head (atomically) with the totals and virtual datasets over the segments."""
        self._write_head()

    def _segments(self) -> list[Path]:
        return sorted(self.dir.glob("[0-9]" * 6 + ".h5"))

    def _resume(self, warn: Callable[[str], None]) -> None:
        self.dir.mkdir(exist_ok=True)
        for tmp in self.dir.glob(".tmp-*"):
            tmp.unlink()
        good: list[tuple[Path, int]] = []
        bad: list[str] = []
        for seg in self._segments():
            try:
                good.append((seg, _check_segment(seg, self.fields, self.config_hash)))
            except DatasetError as err:
                bad.append(f"{seg.name} ({err.args[0].split(': ', 1)[-1]})")
                seg.rename(seg.with_name(seg.name + ".bad"))
        for k, (seg, _) in enumerate(good):  # close the gaps: segments are numbered 0, 1, ...
            if seg.name != f"{k:06d}.h5":
                seg.rename(self.dir / f"{k:06d}.h5")
        self._frames = [n for _, n in good]
        if bad:
            warn(f"{self.path}: set aside {len(bad)} damaged episode(s) ({'; '.join(bad)}); kept {len(good)}")

    def _convert(self, found: dict[str, Any], warn: Callable[[str], None]) -> None:
        """A single file of an earlier version: its intact episodes become segments, then the head replaces it."""
        try:
            arrays, _, dropped = _read_single(self.path, self.fields, tuple(self.fields), salvage=True)
        except DatasetError as err:
            raise DatasetError(f"{err.args[0]}; use a new --out or --force") from None
        if self.dir.exists():
            shutil.rmtree(self.dir)  # a conversion killed half-way: start it again
        self.dir.mkdir(parents=True)
        bounds = episode_bounds(arrays["episode"]) if len(arrays["episode"]) else []
        for k, (a, b) in enumerate(bounds):
            episode = {name: v[a:b] for name, v in arrays.items()}
            episode["episode"] = np.full(b - a, k, np.int32)
            self.append(episode)
        self._attrs = {**found, "config_hash": self.config_hash}
        self._write_head()
        if dropped:
            warn(f"{self.path}: converted to segments; dropped {dropped}; kept {len(bounds)} episode(s)")

    def _write_head(self) -> None:
        write_head(self.path, self._attrs, self.fields, self._frames)


def write_head(path: Path, attrs: Mapping[str, Any], fields: Fields, frames: list[int]) -> None:
    """A dataset's head over its segments folder's first ``len(frames)`` segments (of those row counts).

    Written to a temporary and renamed over ``path``, so a kill leaves the old head.
    """
    folder = segments_dir(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    total = sum(frames)
    with h5py.File(tmp, "w") as f:
        for key, value in attrs.items():
            if key not in ("schema_version", "layout", "segments", "fields", "episodes", "frames"):
                f.attrs[key] = value
        f.attrs["schema_version"] = SCHEMA_VERSION
        f.attrs["layout"] = LAYOUT
        f.attrs["segments"] = folder.name
        f.attrs["fields"] = _fields_json(fields)
        f.attrs["episodes"], f.attrs["frames"] = len(frames), total
        if total:
            for name, (shape, dtype) in fields.items():
                layout = h5py.VirtualLayout(shape=(total, *shape), dtype=np.dtype(dtype))
                row = 0
                for k, n in enumerate(frames):
                    source = h5py.VirtualSource(f"{folder.name}/{k:06d}.h5", name, shape=(n, *shape))
                    layout[row : row + n] = source
                    row += n
                f.create_virtual_dataset(name, layout)
    _fsync(tmp)
    os.replace(tmp, path)


def copy_dataset(src: Path, dst: Path) -> Path:
    """Copy a dataset (head and segments, or a single file of an earlier version) to ``dst``."""
    src, dst = Path(src), Path(dst)
    attrs = _head_attrs(src, "cannot copy it")
    remove_dataset(dst)
    if attrs.get("layout") != LAYOUT:
        shutil.copyfile(src, dst)
        return dst
    folder = src.parent / str(attrs.get("segments", segments_dir(src).name))
    shutil.copytree(folder, segments_dir(dst), ignore=shutil.ignore_patterns(".tmp-*"))
    fields: Fields = {
        n: (tuple(shape), np.dtype(dtype).type) for n, (shape, dtype) in json.loads(attrs["fields"]).items()
    }
    frames = []
    for seg in sorted(segments_dir(dst).glob("[0-9]" * 6 + ".h5")):
        with h5py.File(seg, "r") as f:
            frames.append(int(f.attrs["frames"]))
    write_head(dst, attrs, fields, frames)
    return dst


def _head_attrs(path: Path, doing: str) -> dict[str, Any]:
    try:
        with h5py.File(path, "r") as f:
            return dict(f.attrs)
    except OSError as err:
        raise DatasetError(
            f"{path}: {doing}, not a readable HDF5 file (truncated or corrupt?): {err}; use a new --out or --force"
        ) from None


def _check_segment(seg: Path, fields: Fields, config_hash: str, read: bool = False) -> Any:
    """A committed segment's row count (``read``: its ``fields``' rows), checked first.

    Its config and fields must be the dataset's; the file is opened once either way.
    """
    try:
        with h5py.File(seg, "r") as f:
            if f.attrs.get("config_hash") != config_hash:
                raise DatasetError(f"{seg}: from another config")
            for name, (shape, dtype) in fields.items():
                if (problem := _field_problem(f, name, shape, dtype)) is not None:
                    raise DatasetError(f"{seg}: {problem}")
            return {n: f[n][:] for n in fields} if read else int(f.attrs["frames"])
    except OSError as err:
        raise DatasetError(f"{seg}: unreadable ({err})") from None


def _field_problem(f: h5py.File, name: str, shape: tuple[int, ...], dtype: type) -> str | None:
    """What is wrong with field ``name`` of an open file (None: rows of ``shape`` and ``dtype``)."""
    ds = f.get(name)
    if not isinstance(ds, h5py.Dataset):
        return f"missing dataset '{name}'"
    if ds.shape[1:] != shape or ds.dtype != np.dtype(dtype):
        return f"dataset '{name}' is {ds.dtype}{list(ds.shape[1:])}, expected {np.dtype(dtype)}{list(shape)}"
    return None


def episode_bounds(episode: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) rows of each run of equal episode ids."""
    starts = np.flatnonzero(np.r_[True, np.diff(episode) != 0])
    return list(zip(starts.tolist(), [*starts[1:].tolist(), len(episode)], strict=True))


def field_shape(path: Path, name: str) -> tuple[int, ...] | None:
    """A field's row shape in a dataset (head or single file), or None if it has none or is unreadable."""
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("layout") == LAYOUT:
                shape = json.loads(f.attrs["fields"]).get(name)
                return tuple(shape[0]) if shape is not None else None
            return tuple(f[name].shape[1:]) if name in f else None
    except (OSError, KeyError, ValueError):
        return None


def read_validated(
    path: Path, spec: Fields, names: tuple[str, ...] | None, salvage: bool = False
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read ``names`` (default all of ``spec``) after checking schema, shapes and dtypes.

    ``salvage``: damaged episodes are left out with a one-line warning instead of refused.
    Episode ids are renumbered 0, 1, ... in the order read.
    """
    if not path.is_file():
        hint = (
            f" (its segments folder {segments_dir(path).name} is there)"
            if segments_dir(path).is_dir()
            else ""
        )
        raise DatasetError(f"{path}: file not found{hint}")
    attrs = _head_attrs(path, "cannot read it")
    if attrs.get("schema_version") != SCHEMA_VERSION:
        raise DatasetError(
            f"{path}: schema_version {attrs.get('schema_version')!r}, expected {SCHEMA_VERSION}"
        )
    for key in ("frames", "episodes", "config"):
        if key not in attrs:
            raise DatasetError(f"{path}: missing attribute '{key}'")
    names = names or tuple(spec)
    for name in names:
        if name not in spec:
            raise DatasetError(f"{path}: unknown field '{name}'")
    if attrs.get("layout") == LAYOUT:
        held = json.loads(attrs.get("fields", "{}"))
        for name in names:
            shape, dtype = spec[name]
            if name not in held:
                raise DatasetError(f"{path}: missing dataset '{name}'")
            if tuple(held[name][0]) != shape or np.dtype(held[name][1]) != np.dtype(dtype):
                found = f"{np.dtype(held[name][1])}{list(held[name][0])}"
                raise DatasetError(
                    f"{path}: dataset '{name}' is {found}, expected {np.dtype(dtype)}{list(shape)}"
                )
        out, dropped, count = _read_segments(path, spec, names, attrs, salvage)
    else:
        out, count, dropped = _read_single(path, spec, names, salvage)
    if dropped:
        warn(f"{path}: dropped {dropped}; loaded {count} episode(s)")
    attrs["episodes"], attrs["frames"] = count, len(next(iter(out.values()))) if out else 0
    return out, attrs


def _read_segments(
    path: Path, spec: Fields, names: tuple[str, ...], attrs: dict[str, Any], salvage: bool
) -> tuple[dict[str, np.ndarray], str, int]:
    folder = path.parent / str(attrs.get("segments", segments_dir(path).name))
    segments = sorted(folder.glob("[0-9]" * 6 + ".h5")) if folder.is_dir() else []
    parts: dict[str, list[np.ndarray]] = {n: [] for n in names}
    dropped: list[str] = []
    expected = 0
    for seg in segments:
        number = int(seg.stem)
        if number != expected:
            missing = f"segment {expected:06d}.h5" + (
                f" to {number - 1:06d}.h5" if number - 1 > expected else ""
            )
            if not salvage:
                raise DatasetError(f"{folder}: {missing} missing; load with salvage=True to read the rest")
            dropped.append(f"{missing} (missing)")
        expected = number + 1
        try:
            rows = _check_segment(seg, {n: spec[n] for n in names}, str(attrs.get("config_hash")), read=True)
        except (DatasetError, OSError) as err:
            why = err.args[0] if isinstance(err, DatasetError) else f"{seg}: unreadable ({err})"
            if not salvage:
                raise DatasetError(
                    f"{why}; resume the recording to set it aside and record it again, "
                    "or load with salvage=True to read the rest"
                ) from None
            dropped.append(f"{seg.name} ({why.split(': ', 1)[-1]})")
            continue
        if "episode" in rows:
            rows["episode"] = np.full(len(rows["episode"]), len(parts[names[0]]), np.int32)
        for n in names:
            parts[n].append(rows[n])
    if not segments and attrs.get("episodes", 0):
        raise DatasetError(f"{path}: its segments folder {folder.name} is missing or empty")
    count = len(parts[names[0]]) if names else 0
    out = {n: np.concatenate(v) if v else np.zeros((0, *spec[n][0]), spec[n][1]) for n, v in parts.items()}
    return out, "; ".join(dropped), count


def _read_single(
    path: Path, spec: Fields, names: tuple[str, ...], salvage: bool
) -> tuple[dict[str, np.ndarray], int, str]:
    """A single-file dataset of an earlier version; ``salvage`` keeps the episodes that read back."""
    with h5py.File(path, "r") as f:
        frames = int(f.attrs["frames"])
        for name in names:
            if (problem := _field_problem(f, name, *spec[name])) is not None:
                raise DatasetError(f"{path}: {problem}")
            ds = f[name]
            if ds.shape[0] < frames:
                raise DatasetError(
                    f"{path}: dataset '{name}' has {ds.shape[0]} rows, attributes say {frames}"
                )
        out: dict[str, np.ndarray] = {}
        try:
            for name in names:
                out[name] = f[name][:frames]
        except OSError as err:
            if not salvage:
                raise DatasetError(
                    f"{path}: dataset '{name}' is unreadable (a damaged chunk: {err}); rerun the command "
                    "that recorded it to keep the intact episodes (it resumes), or load with salvage=True"
                ) from None
        else:
            episodes = (
                len(episode_bounds(out["episode"]))
                if "episode" in out and frames
                else int(f.attrs["episodes"])
            )
            return out, episodes, ""
        return _salvage_single(path, f, spec, names, frames)


def _salvage_single(
    path: Path, f: h5py.File, spec: Fields, names: tuple[str, ...], frames: int
) -> tuple[dict[str, np.ndarray], int, str]:
    """The episodes of a damaged single file whose rows all read back, and what was dropped."""
    try:
        episode = f["episode"][:frames]
    except (OSError, KeyError):
        raise DatasetError(
            f"{path}: its episode index is unreadable, so no episode can be told apart; use a new --out or --force"
        ) from None
    parts: dict[str, list[np.ndarray]] = {n: [] for n in names}
    lost: list[int] = []
    bounds = episode_bounds(episode)
    for k, (a, b) in enumerate(bounds):
        try:
            rows = {n: f[n][a:b] for n in names}
        except OSError:
            lost.append(k)
            continue
        if "episode" in rows:
            rows["episode"] = np.full(b - a, len(parts[names[0]]), np.int32)
        for n in names:
            parts[n].append(rows[n])
    kept = len(bounds) - len(lost)
    out = {n: np.concatenate(v) if v else np.zeros((0, *spec[n][0]), spec[n][1]) for n, v in parts.items()}
    shown = ", ".join(map(str, lost[:8])) + (", ..." if len(lost) > 8 else "")
    return out, kept, f"{len(lost)} of {len(bounds)} episode(s) with unreadable data (episodes {shown})"
