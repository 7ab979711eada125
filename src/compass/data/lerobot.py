"""Recorded episodes as a LeRobot v3.0 dataset (``compass dataset export --format lerobot``).

A teacher demonstration file (or a folder of shards) becomes the layout that LeRobot's
``LeRobotDataset(repo_id, root=...)`` reads:

- ``meta/info.json``: ``codebase_version`` v3.0, ``fps`` (the control rate), ``robot_type``
  (the embodiment's name), the features with shapes, dtypes and names, the path templates;
- ``meta/tasks.parquet``, ``meta/episodes/chunk-000/file-000.parquet``, ``meta/stats.json``;
- ``data/chunk-000/file-KKK.parquet``: one row per control step with the standard index
  columns (``timestamp``, ``frame_index``, ``episode_index``, ``index``, ``task_index``);
- ``videos/observation.images.front/chunk-000/file-KKK.mp4``: the camera, H.264, the
  episodes of a data file concatenated at constant fps.

The features (``FEATURES`` says what each holds): the camera; ``observation.state``, the
measured velocity; the route and its mask; the goal's heading; the previous executed
command; ``observation.embodiment``, the robot's physical embedding (the 16 features of
``compass.sim.bodies.physical_features``, what the physical-e generalist is conditioned on);
``action``, the teacher's command (the label IL trains on); ``action.executed``, the command
executed after the injected noise; ``next.done`` and ``next.success``. Each episode's task
string names the robot and the route kind its route input was drawn from.

The export is atomic: it is written to a hidden ``.NAME.partial-PID`` folder beside ``out``
and renamed into place when complete, so a killed export leaves nothing that looks like a
dataset. Needs the ``lerobot`` extra (pyarrow, av, pandas).
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from compass.data.demos import demo_route, load_demos
from compass.data.episodes import DatasetError, EpisodeWriter, episode_bounds, field_shape, remove_dataset
from compass.data.specialists import load_specialist_data
from compass.interface import CONTROL_HZ, ROUTE_SEGMENTS
from compass.sim.bodies import physical_features
from compass.sim.embodiments import get_embodiment

CODEBASE_VERSION = "v3.0"
VIDEO_KEY = "observation.images.front"
CHUNKS_SIZE = 1000
"""Files per chunk folder (LeRobot's default)."""
FRAMES_PER_FILE = 20_000
"""Control steps per data / video file: a file holds whole episodes up to about this many."""
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
CRF = 18
"""x264 quality (lower is closer to the recorded frames; LeRobot's own default is 30)."""
GOP = 2
"""Frames between key frames (LeRobot's default: fast random access when training)."""
IMAGE_STATS_FRAMES = 1000
"""Camera statistics are computed on at most this many evenly spaced frames."""
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
VEL = ["vx", "vy", "wz"]

Features = dict[str, tuple[str, str, list[str] | None]]
"""LeRobot key -> (compass field, dtype, names; None: ``<key>_<i>``)."""
_SEGMENT_NAMES = [f"seg{i}_{c}" for i in range(ROUTE_SEGMENTS) for c in ("x0", "y0", "x1", "y1")]
DEMO_FEATURES: Features = {
    "observation.state": ("speed", "float32", VEL),
    "observation.route": ("route", "float32", _SEGMENT_NAMES),
    "observation.route_mask": ("route_mask", "bool", [f"seg{i}" for i in range(ROUTE_SEGMENTS)]),
    "observation.goal_heading": ("goal_heading", "float32", ["cos", "sin"]),
    "observation.prev_action": ("prev_action", "float32", VEL),
    "action": ("action", "float32", VEL),
    "action.executed": ("executed", "float32", VEL),
    "next.done": ("done", "bool", None),
    "next.success": ("success", "bool", None),
}
"""A demonstration's per-step features (plus the camera video and the embodiment)."""
SPECIALIST_FEATURES: Features = {
    "observation.latent": ("p_hat", "float32", None),
    "action": ("action", "float32", VEL),
    "action.std": ("action_std", "float32", VEL),
    "next.done": ("done", "bool", None),
    "next.success": ("success", "bool", None),
    "next.fall": ("fall", "bool", None),
}
"""A specialist rollout's per-step features (plus the embodiment): the base's latent
``p_hat`` and the specialist's Gaussian, what distillation trains on."""


class ExportError(DatasetError):
    """The export cannot start: missing extra, existing output, or a source it cannot export."""


@dataclass(frozen=True)
class ExportSummary:
    """What an export wrote."""

    out: Path
    kind: str
    episodes: int
    frames: int
    files: int
    seconds: float


def _modules() -> tuple[Any, Any, Any, Any]:
    try:
        import av
        import pandas as pd
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as err:
        raise ExportError(
            f"the LeRobot export needs pyarrow, av and pandas ({err.name} is missing): "
            "pip install 'compass-nav[lerobot]'"
        ) from None
    return av, pa, pq, pd


def task_string(robot: str, route: str | None, on_route: bool = True) -> str:
    """An episode's task: the robot and the route its route input was drawn from."""
    if route is None:
        return f"{robot}: drive to the goal, avoiding what the map misses (residual specialist)"
    kind = f"the {route} route" if on_route else "the straight line to the goal"
    return f"{robot}: drive to the goal along {kind}, avoiding what the map misses"


def _load(src: Path) -> tuple[str, dict[str, np.ndarray], dict[str, Any], Features]:
    """(kind, arrays, attributes, features) of a demonstration or specialist dataset."""
    if src.is_file() and _is_specialist(src):
        arrays, attrs = load_specialist_data(src)
        return "specialist", arrays, attrs, SPECIALIST_FEATURES
    fields = ("rgb", "episode", "route_kind", *(f for f, _, _ in DEMO_FEATURES.values()))
    arrays, attrs = load_demos(src, fields)
    return "demos", arrays, attrs, DEMO_FEATURES


def checked_bounds(src: Path, episode: np.ndarray, done: np.ndarray) -> list[tuple[int, int]]:
    """``episode_bounds``, checked: ids 0, 1, ... in order, ``done`` on each episode's last row."""
    if len(episode) == 0:
        raise ExportError(f"{src}: holds no complete episode")
    bounds = episode_bounds(episode)
    starts = np.array([a for a, _ in bounds])
    ends = np.array([b for _, b in bounds])
    ids = episode[starts]
    if not np.array_equal(ids, np.arange(len(starts))):
        k = int(np.flatnonzero(ids != np.arange(len(starts)))[0])
        raise ExportError(f"{src}: episode ids are not 0, 1, ... in order (row {starts[k]} has {ids[k]})")
    if not np.array_equal(np.flatnonzero(done), ends - 1):
        k = int(np.flatnonzero(~done[ends - 1])[0]) if not done[ends - 1].all() else 0
        raise ExportError(
            f"{src}: episode {k} has mismatched lengths: its rows and its 'done' flags disagree"
        )
    return bounds


def export_lerobot(
    src: str | Path,
    out: str | Path,
    force: bool = False,
    frames_per_file: int = FRAMES_PER_FILE,
    progress: Callable[[int, int], None] | None = None,
) -> ExportSummary:
    """Export a recorded dataset ``src`` as a LeRobot v3.0 dataset ``out``.

    ``src``: teacher demonstrations (a file or a folder of shards; with the camera as video)
    or one specialist rollout file (``compass record``; its latent and Gaussian, no camera).
    ``out`` must not exist (``force``: it is replaced, once the new one is complete).
    ``progress(done, total)`` is called after each episode. Raises ``ExportError`` /
    ``DatasetError`` / ``ConfigError`` with a one-line message for a missing extra, an
    existing ``out``, an unreadable or foreign source, mismatched episode lengths, or a robot
    whose embedding cannot be computed; nothing is written then.
    """
    av, pa, pq, pd = _modules()
    src, out = Path(src), Path(out)
    if out.exists() and not force:
        what = "a LeRobot dataset" if (out / "meta" / "info.json").is_file() else "something"
        raise ExportError(f"{out}: holds {what} already; use another --out or --force")
    t0 = time.perf_counter()
    kind, arrays, attrs, features = _load(src)
    bounds = checked_bounds(src, arrays["episode"], arrays["done"])
    robot = str(attrs["embodiment"])
    embodiment = np.asarray(physical_features(get_embodiment(robot)), np.float32)
    route = demo_route(attrs) if kind == "demos" else None
    tasks: list[str] = []
    ep_tasks = []
    for a, _ in bounds:
        text = task_string(robot, route, kind != "demos" or bool(arrays["route_kind"][a]))
        if text not in tasks:
            tasks.append(text)
        ep_tasks.append(tasks.index(text))
    frames = len(arrays["episode"])
    video_size = arrays["rgb"].shape[1:3] if kind == "demos" else None

    out.parent.mkdir(parents=True, exist_ok=True)
    for stale in [*out.parent.glob(f".{out.name}.partial-*"), *out.parent.glob(f".{out.name}.old-*")]:
        shutil.rmtree(stale, ignore_errors=True)
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    tmp.mkdir()
    try:
        files = _group(bounds, frames_per_file)
        episodes: list[dict[str, Any]] = []
        for file_index, group in enumerate(files):
            chunk, index_in_chunk = divmod(file_index, CHUNKS_SIZE)
            where = {"chunk_index": chunk, "file_index": index_in_chunk}
            video = tmp / VIDEO_PATH.format(video_key=VIDEO_KEY, **where)
            with _VideoWriter(av, video, video_size) as writer:
                columns: dict[str, list[np.ndarray]] = {}
                for ep in group:
                    a, b = bounds[ep]
                    row: dict[str, Any] = {
                        "episode_index": ep,
                        "tasks": [tasks[ep_tasks[ep]]],
                        "length": b - a,
                        "data/chunk_index": chunk,
                        "data/file_index": index_in_chunk,
                        "dataset_from_index": a,
                        "dataset_to_index": b,
                    }
                    if video_size is not None:
                        row[f"videos/{VIDEO_KEY}/chunk_index"] = chunk
                        row[f"videos/{VIDEO_KEY}/file_index"] = index_in_chunk
                        row[f"videos/{VIDEO_KEY}/from_timestamp"] = writer.frames / CONTROL_HZ
                        writer.write(arrays["rgb"][a:b])
                        row[f"videos/{VIDEO_KEY}/to_timestamp"] = writer.frames / CONTROL_HZ
                    row |= {"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0}
                    row["success"] = bool(arrays["success"][a])
                    episodes.append(row)
                    cols = _episode_columns(features, arrays, a, b, ep, ep_tasks[ep], embodiment)
                    for key, value in cols.items():
                        columns.setdefault(key, []).append(value)
                    if progress is not None:
                        progress(len(episodes), len(bounds))
            data = tmp / DATA_PATH.format(**where)
            data.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(_table(pa, {k: np.concatenate(v) for k, v in columns.items()}), data)
        episodes_file = tmp / EPISODES_PATH
        episodes_file.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(episodes), episodes_file)
        pd.DataFrame({"task_index": range(len(tasks))}, index=pd.Index(tasks, name="task")).to_parquet(
            tmp / "meta" / "tasks.parquet"
        )
        stats = _stats(features, arrays, embodiment, frames, video_size is not None)
        (tmp / "meta" / "stats.json").write_text(json.dumps(stats, indent=1))
        info = _info(
            kind, robot, features, arrays, attrs, len(bounds), len(tasks), len(embodiment), video_size
        )
        (tmp / "meta" / "info.json").write_text(json.dumps(info, indent=2))
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        if out.exists():  # moved aside whole, so a kill never leaves half of it at ``out``
            out.rename(old)
        tmp.rename(out)
        shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return ExportSummary(out, kind, len(bounds), frames, len(files), time.perf_counter() - t0)


def _is_specialist(path: Path) -> bool:
    return field_shape(path, "p_hat") is not None


def _group(bounds: list[tuple[int, int]], frames_per_file: int) -> list[list[int]]:
    """Episodes per file: whole episodes, a new file once one holds ``frames_per_file`` steps."""
    files: list[list[int]] = [[]]
    size = 0
    for ep, (a, b) in enumerate(bounds):
        if files[-1] and size + (b - a) > frames_per_file:
            files.append([])
            size = 0
        files[-1].append(ep)
        size += b - a
    return files


def _episode_columns(
    features: Features,
    arrays: dict[str, np.ndarray],
    a: int,
    b: int,
    ep: int,
    task: int,
    embodiment: np.ndarray,
) -> dict[str, np.ndarray]:
    t = b - a
    cols: dict[str, np.ndarray] = {k: arrays[f][a:b].reshape(t, -1) for k, (f, _, _) in features.items()}
    cols["observation.embodiment"] = np.broadcast_to(embodiment, (t, len(embodiment)))
    cols["timestamp"] = (np.arange(t) / CONTROL_HZ).astype(np.float32)
    cols["frame_index"] = np.arange(t, dtype=np.int64)
    cols["episode_index"] = np.full(t, ep, np.int64)
    cols["index"] = np.arange(a, b, dtype=np.int64)
    cols["task_index"] = np.full(t, task, np.int64)
    return cols


def _table(pa: Any, columns: dict[str, np.ndarray]) -> Any:
    """A pyarrow table: (T, 1) columns as scalars, (T, n) as fixed-size lists (LeRobot's shapes)."""
    arrays, names = [], []
    for key, value in columns.items():
        if value.ndim == 2 and value.shape[1] == 1:
            value = value[:, 0]
        if value.ndim == 1:
            arrays.append(pa.array(value))
        else:
            flat = pa.array(np.ascontiguousarray(value).reshape(-1))
            arrays.append(pa.FixedSizeListArray.from_arrays(flat, value.shape[1]))
        names.append(key)
    return pa.Table.from_arrays(arrays, names=names)


class _VideoWriter:
    """Frames appended to one H.264 mp4 at the control rate, pts = frame number (``size`` None: no video)."""

    def __init__(self, av: Any, path: Path, size: tuple[int, int] | None):
        self.av = av
        self.frames = 0
        self.container: Any = None
        if size is None:
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        self.container = av.open(str(path), "w")
        rate = Fraction(int(CONTROL_HZ))
        self.stream = self.container.add_stream(
            "libx264", rate=rate, options={"crf": str(CRF), "g": str(GOP)}
        )
        self.stream.height, self.stream.width = size
        self.stream.pix_fmt = "yuv420p"
        self.stream.codec_context.time_base = 1 / rate

    def __enter__(self) -> _VideoWriter:
        return self

    def write(self, rgb: np.ndarray) -> None:
        for image in rgb:
            frame = self.av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24")
            frame.pts = self.frames
            self.container.mux(self.stream.encode(frame))
            self.frames += 1

    def __exit__(self, *exc: object) -> None:
        if self.container is None:
            return
        if exc[0] is None:
            self.container.mux(self.stream.encode(None))
        self.container.close()


def _feature_stats(x: np.ndarray, axis: tuple[int, ...] = (0,), keepdims: bool = False) -> dict[str, Any]:
    x = x.astype(np.float64)
    out = {
        "min": x.min(axis=axis, keepdims=keepdims),
        "max": x.max(axis=axis, keepdims=keepdims),
        "mean": x.mean(axis=axis, keepdims=keepdims),
        "std": x.std(axis=axis, keepdims=keepdims),
    }
    if not keepdims:
        for q in QUANTILES:
            out[f"q{round(q * 100):02d}"] = np.quantile(x, q, axis=0)
    return {k: np.atleast_1d(v).tolist() for k, v in out.items()}


def _stats(
    features: Features, arrays: dict[str, np.ndarray], embodiment: np.ndarray, frames: int, video: bool
) -> dict[str, Any]:
    """``meta/stats.json``: per feature min / max / mean / std / count (and quantiles)."""
    stats: dict[str, Any] = {}
    for key, (field, _, _) in features.items():
        stats[key] = _feature_stats(arrays[field].reshape(frames, -1))
    stats["observation.embodiment"] = _feature_stats(np.broadcast_to(embodiment, (frames, len(embodiment))))
    if video:
        idx = np.linspace(0, frames - 1, min(frames, IMAGE_STATS_FRAMES)).astype(np.int64)
        images = arrays["rgb"][idx].astype(np.float32).transpose(0, 3, 1, 2) / 255.0  # (n, 3, H, W)
        image = _feature_stats(images, axis=(0, 2, 3), keepdims=True)
        stats[VIDEO_KEY] = {k: np.asarray(v).reshape(3, 1, 1).tolist() for k, v in image.items()}
    for key in stats:
        stats[key]["count"] = [frames]
    return stats


def _plain(value: Any) -> Any:
    """An HDF5 attribute as a JSON value."""
    return value.item() if isinstance(value, np.generic) else value


def _info(
    kind: str,
    robot: str,
    spec: Features,
    arrays: dict[str, np.ndarray],
    attrs: dict[str, Any],
    episodes: int,
    tasks: int,
    embedding: int,
    size: tuple[int, int] | None,
) -> dict[str, Any]:
    features: dict[str, Any] = {}
    if size is not None:
        h, w = (int(v) for v in size)
        features[VIDEO_KEY] = {
            "dtype": "video",
            "shape": [h, w, 3],
            "names": ["height", "width", "channels"],
            "info": {
                "video.height": h,
                "video.width": w,
                "video.codec": "h264",
                "video.pix_fmt": "yuv420p",
                "video.is_depth_map": False,
                "video.fps": int(CONTROL_HZ),
                "video.channels": 3,
                "has_audio": False,
            },
        }
    frames = len(arrays["episode"])
    for key, (field, dtype, names) in spec.items():
        width = arrays[field].reshape(frames, -1).shape[1]
        if names is None and width > 1:
            names = [f"{key.rsplit('.', 1)[-1]}_{i}" for i in range(width)]
        features[key] = {"dtype": dtype, "shape": [width], "names": names}
    features["observation.embodiment"] = {
        "dtype": "float32",
        "shape": [embedding],
        "names": [f"physical_{i}" for i in range(embedding)],
    }
    for key, dtype in (
        ("timestamp", "float32"),
        ("frame_index", "int64"),
        ("episode_index", "int64"),
        ("index", "int64"),
        ("task_index", "int64"),
    ):
        features[key] = {"dtype": dtype, "shape": [1], "names": None}
    return {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": robot,
        "total_episodes": episodes,
        "total_frames": frames,
        "total_tasks": tasks,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": int(CONTROL_HZ),
        "splits": {"train": f"0:{episodes}"},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH if size is not None else None,
        "features": features,
        "compass": {"kind": kind, "attrs": {k: _plain(v) for k, v in attrs.items()}},
    }


def import_lerobot(src: str | Path, out: str | Path, force: bool = False) -> Path:
    """Read a specialist rollout exported by ``export_lerobot`` back into its HDF5 schema.

    The result is what ``compass record`` wrote (same arrays, same attributes), so
    ``compass distill`` trains on it. Demonstration exports are refused: they carry no depth
    or semantic images, which the demonstration schema holds. Raises ``ExportError`` with a
    one-line message for a folder that is not such a dataset, or an existing ``out``.
    """
    _, pa, pq, _ = _modules()
    from compass.data.specialists import specialist_fields

    src, out = Path(src), Path(out)
    info_file = src / "meta" / "info.json"
    if not info_file.is_file():
        raise ExportError(f"{src}: not a LeRobot dataset (no meta/info.json)")
    info = json.loads(info_file.read_text())
    if info.get("codebase_version") != CODEBASE_VERSION:
        raise ExportError(
            f"{src}: codebase_version {info.get('codebase_version')!r}, expected {CODEBASE_VERSION}"
        )
    meta = info.get("compass", {})
    if meta.get("kind") != "specialist":
        raise ExportError(
            f"{src}: not a specialist rollout exported by compass (kind {meta.get('kind')!r}); "
            "only those import (a demonstration export has no depth or semantics)"
        )
    if out.exists() and not force:
        raise ExportError(f"{out}: exists; use another --out or --force")
    files = sorted((src / "data").glob("chunk-*/file-*.parquet"))
    columns: dict[str, list[np.ndarray]] = {}
    for f in files:
        table = pq.read_table(f)
        for key in (*SPECIALIST_FEATURES, "episode_index"):
            column = table.column(key).combine_chunks()
            if pa.types.is_fixed_size_list(column.type):
                flat = column.flatten().to_numpy(zero_copy_only=False)
                values = flat.reshape(len(column), column.type.list_size)
            else:
                values = column.to_numpy(zero_copy_only=False)
            columns.setdefault(key, []).append(values)
    if not files or sum(len(v) for v in columns["episode_index"]) != info["total_frames"]:
        raise ExportError(
            f"{src}: its data files do not hold the {info['total_frames']} frames info.json says"
        )
    data = {key: np.concatenate(v) for key, v in columns.items()}
    attrs = dict(meta["attrs"])
    width = data["observation.latent"].shape[1]
    fields = specialist_fields(width)
    arrays = {field: data[key] for key, (field, _, _) in SPECIALIST_FEATURES.items()}
    arrays["episode"] = data["episode_index"]
    arrays = {k: v.astype(fields[k][1]).reshape(len(v), *fields[k][0]) for k, v in arrays.items()}
    bounds = checked_bounds(src, arrays["episode"], arrays["done"])
    out.parent.mkdir(parents=True, exist_ok=True)
    remove_dataset(out)
    config_hash = str(attrs.pop("config_hash"))
    for key in ("schema_version", "episodes", "frames", "layout", "fields"):
        attrs.pop(key, None)
    writer = EpisodeWriter(out, fields, attrs, config_hash)
    try:
        for a, b in bounds:
            writer.append({k: v[a:b] for k, v in arrays.items()})
        writer.close()
    except BaseException:
        remove_dataset(out)
        raise
    return out
