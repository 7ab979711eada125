"""``Navigator``: an exported policy on ONNX Runtime behind a validated, never-raising ``step``."""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np

from compass.interface import FORMAT, STEP_OUTPUTS
from compass.sim.embodiments import Embodiment, get_embodiment
from compass.sim.estimation import ESTIMATED, OnlineEstimate, mean_reading, unstated
from compass.sim.route import advance, passed_end, path_segments, straight_route

__all__ = ["FORMAT", "MAX_POSITION_M", "Command", "ModelInfo", "Navigator", "Status", "straight_route"]

MAX_POSITION_M = 1.0e4
"""Poses farther than this from the frame origin are treated as corrupt."""


class Status(StrEnum):
    """Why a command is what it is."""

    OK = "ok"
    GOAL_REACHED = "goal_reached"
    NO_GOAL = "no_goal"
    INVALID_INPUT = "invalid_input"
    STALE = "stale"
    MODEL_ERROR = "model_error"


@dataclass(frozen=True)
class Command:
    """A velocity command (vx m/s, vy m/s, wz rad/s) and the reason for it."""

    vx: float
    vy: float
    wz: float
    status: Status = Status.OK
    reason: str = ""

    @property
    def ok(self) -> bool:
        """True when the policy produced this command from valid inputs."""
        return self.status is Status.OK

    @property
    def is_zero(self) -> bool:
        """True for a stop command."""
        return self.vx == 0.0 and self.vy == 0.0 and self.wz == 0.0

    def as_array(self) -> np.ndarray:
        """(3,) float32 (vx, vy, wz)."""
        return np.array([self.vx, self.vy, self.wz], dtype=np.float32)

    @staticmethod
    def stop(status: Status, reason: str) -> Command:
        """A zero-velocity command with its reason."""
        return Command(0.0, 0.0, 0.0, status, reason)


@dataclass(frozen=True)
class ModelInfo:
    """What an exported model is (from its ``compass`` ONNX metadata)."""

    kind: str
    embodiment: str
    image: tuple[int, int]
    deter_dim: int
    stoch_dim: int
    route_segments: int
    segment_length_m: float
    control_hz: float
    embedding: tuple[float, ...] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def route_kind(self) -> str:
        """The route kind the model was trained on (``planned`` for exports that do not say).

        ``replanned``: the global planner's path replanned on the static map plus what the
        robot senses, republished as it changes (Nav2's default behaviour tree replans at
        1 Hz): pass each new path to ``Navigator.set_route``. ``planned``: one path planned on
        the static map. ``straight``: no path; ``Navigator`` uses the line to the goal.
        """
        return str(self.extra.get("route_kind", "planned"))

    @staticmethod
    def from_metadata(text: str, where: str) -> ModelInfo:
        """Parse the metadata JSON, with a one-line error naming the file."""
        try:
            data = json.loads(text)
            if data.get("format") != FORMAT:
                raise ValueError(f"format {data.get('format')!r}, expected {FORMAT!r}")
            emb = data.get("embedding")
            return ModelInfo(
                kind=str(data["kind"]),
                embodiment=str(data["embodiment"]),
                image=(int(data["image"][0]), int(data["image"][1])),
                deter_dim=int(data["deter_dim"]),
                stoch_dim=int(data["stoch_dim"]),
                route_segments=int(data["route_segments"]),
                segment_length_m=float(data["segment_length_m"]),
                control_hz=float(data["control_hz"]),
                embedding=tuple(float(v) for v in emb) if emb is not None else None,
                extra=data,
            )
        except (ValueError, KeyError, TypeError, IndexError) as err:
            raise ValueError(f"{where}: not a compass-nav export ({err})") from err


def _vector(value: Any, name: str, bound: float) -> tuple[np.ndarray | None, str]:
    """(3,) finite float vector with |x| <= bound, or (None, reason)."""
    if isinstance(value, str | bytes) or value is None:
        return None, f"{name}: expected 3 numbers, got {type(value).__name__}"
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        return None, f"{name}: expected 3 numbers, got {type(value).__name__}"
    if arr.shape != (3,):
        return None, f"{name}: expected shape (3,), got {arr.shape}"
    if not np.isfinite(arr).all():
        return None, f"{name}: contains NaN or Inf"
    if np.abs(arr).max() > bound:
        return None, f"{name}: {arr.tolist()} out of range (|x| <= {bound:g})"
    return arr, ""


def _route(value: Any, bound: float) -> tuple[np.ndarray | None, str]:
    """(K, 2) finite float64 path (x, y of (K, 2) or (K, 3) poses, K >= 1), or (None, reason)."""
    if isinstance(value, str | bytes) or value is None:
        return None, f"route: expected a sequence of (x, y) poses, got {type(value).__name__}"
    try:
        arr = np.array(value, dtype=np.float64)  # a copy: the caller may reuse its buffer
    except (TypeError, ValueError, OverflowError):
        return None, f"route: expected a sequence of (x, y) poses, got {type(value).__name__}"
    if arr.size == 0:
        return None, "route: no poses (need at least one)"
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        return None, f"route: expected (K, 2) or (K, 3) poses, got shape {arr.shape}"
    if not np.isfinite(arr).all():
        return None, "route: contains NaN or Inf"
    xy = np.ascontiguousarray(arr[:, :2])
    if np.abs(xy).max() > bound:
        return None, f"route: a pose is out of range (|x| <= {bound:g})"
    return xy, ""


class Navigator:
    """Closed-loop navigation with an exported policy (``compass export``) on ONNX Runtime.

    ``embodiment`` is a built-in name, a YAML path or an ``Embodiment``; default: the one the
    model was exported for. Specialists and generalists only run on the robot they were
    exported for; the base runs on any. Commands are clipped to the robot's velocity limits.

    ``max_gap_s``: a step more than this after the previous one is stale (the world model's
    memory no longer matches the scene): it returns a stop and resets the recurrent state.
    ``clock`` (e.g. ``time.monotonic``, same clock as the stamps) with ``max_age_s`` also
    rejects inputs older than that. ``goal_tolerance`` (m), if set, stops the robot inside it.
    A stamp more than ``max_jump_s`` after the previous step (a glitch, e.g. nanoseconds sent
    as seconds) is refused and does not become the reference, so the next good stamp runs; a
    second stamp that follows the jumped one within ``max_gap_s`` confirms a real pause.

    The route the model sees is the straight line to the goal, or, after ``set_route``, a
    global planner's path cut into robot-frame segments exactly as the simulator does
    (``compass.sim.route``).

    ``estimator`` (an ``estimator.onnx`` from ``compass train estimator``; a physical-embedding
    generalist only): the ``estimate`` fields of the embedding (default: those the robot's
    file leaves out) become the estimator's mean reading of the last 3 s of commands and
    measured velocity, once 3 s have been driven (``compass.sim.estimation.OnlineEstimate``,
    as in the evaluation). ``estimated`` gives the current values in their units.
    """

    def __init__(
        self,
        model_path: str | Path,
        embodiment: str | Path | Embodiment | None = None,
        *,
        threads: int = 1,
        max_gap_s: float = 0.5,
        clock: Callable[[], float] | None = None,
        max_age_s: float = 0.5,
        goal_tolerance: float | None = None,
        max_jump_s: float = 60.0,
        estimator: str | Path | None = None,
        estimate: Sequence[str] | None = None,
    ):
        import onnxruntime as ort

        path = Path(model_path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such model file (export one with `compass export`)")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as err:  # onnxruntime raises its own exception types
            raise ValueError(f"{path}: cannot load the ONNX model ({err})") from err
        meta = self.session.get_modelmeta().custom_metadata_map
        if "compass" not in meta:
            raise ValueError(f"{path}: not a compass-nav export (no 'compass' metadata)")
        self.info = ModelInfo.from_metadata(meta["compass"], str(path))
        if embodiment is None:
            embodiment = self.info.embodiment
        emb = embodiment if isinstance(embodiment, Embodiment) else get_embodiment(embodiment)
        if self.info.kind != "base" and emb.name != self.info.embodiment:
            raise ValueError(
                f"{path}: this {self.info.kind} was exported for '{self.info.embodiment}', not '{emb.name}' "
                f"(re-export it with --embodiment {emb.name})"
            )
        self.embodiment = emb
        lim = emb.limits
        self.low = np.array([lim.vx_min, -lim.vy_max, -lim.wz_max], dtype=np.float32)
        self.high = lim.as_array()
        self.speed_bound = float(2.0 * np.abs(np.concatenate([self.low, self.high])).max() + 0.5)
        self.max_gap_s, self.max_age_s = float(max_gap_s), float(max_age_s)
        self.max_jump_s = float(max_jump_s)
        self.clock = clock
        self.goal_tolerance = goal_tolerance
        self.input_names = {i.name for i in self.session.get_inputs()}
        self.goal: np.ndarray | None = None
        self.path: np.ndarray | None = None
        """(K, 2) route in the odometry frame (``set_route``), or None: the straight line."""
        self.progress = 0
        """Index of the path point the robot last was nearest to (never moves backwards)."""
        self.route_error: str | None = None
        """Why the last ``set_route`` was rejected; ``step`` stops until a valid route or goal."""
        self.line_start: np.ndarray | None = None
        """Without a route: where the straight line to the goal started (the first pose after it came)."""
        self.line_ended = False
        """Without a route: the robot has passed the goal (``passed_end``, latched as in the simulator)."""
        self.online: OnlineEstimate | None = None
        self.estimator = None
        if estimator is not None:
            self._load_estimator(Path(estimator), path, embodiment, estimate, ort, opts)
        self.last_action = np.zeros((1, 3), dtype=np.float32)
        self.reset()

    def _load_estimator(
        self, file: Path, model: Path, robot: object, estimate: Sequence[str] | None, ort: Any, opts: Any
    ) -> None:
        if self.info.extra.get("embedding_kind") != "physical":
            raise ValueError(
                f"{model}: only a physical-embedding generalist reads an estimated embedding "
                "(re-export one with this version if it is one)"
            )
        if not file.is_file():
            raise FileNotFoundError(f"{file}: no such estimator (train one with `compass train estimator`)")
        self.estimator = ort.InferenceSession(str(file), opts, providers=["CPUExecutionProvider"])
        meta = json.loads(self.estimator.get_modelmeta().custom_metadata_map.get("compass", "{}"))
        if meta.get("kind") != "body_estimator" or tuple(meta.get("features", ())) != ESTIMATED:
            raise ValueError(
                f"{file}: not a body estimator of this version (train one with `compass train estimator`)"
            )
        if meta.get("physical_norm") != self.info.extra.get("physical_norm", meta.get("physical_norm")):
            raise ValueError(f"{file}: estimates another normalisation of the embedding than {model}'s")
        if estimate is None:
            estimate = unstated(robot) if isinstance(robot, (str, Path)) else ()
        assert self.info.embedding is not None
        self.online = OnlineEstimate(self.info.embedding, estimate)

    @property
    def estimated(self) -> dict[str, float]:
        """The estimated fields' current values in their units (empty before the first reading)."""
        return {} if self.online is None else mean_reading([self.online])[1]

    def reset(self, estimate_window: bool = True) -> None:
        """Forget the recurrent state, the previous command and the last timestamp.

        With an estimator, also the window of velocities it reads (not its readings so far),
        unless ``estimate_window`` is False (a new goal: the robot drove on without a gap).
        """
        self.h = np.zeros((1, self.info.deter_dim), dtype=np.float32)
        self.z = np.zeros((1, self.info.stoch_dim), dtype=np.float32)
        self.prev_action = np.zeros((1, 3), dtype=np.float32)
        self.last_stamp: float | None = None
        self._jumped: float | None = None
        """A refused stamp far ahead of ``last_stamp``, kept to confirm a real pause."""
        if self.online is not None and estimate_window:
            self.online.restart(np.ones(1, dtype=bool))
            self.last_action[:] = 0.0

    def set_goal(self, pose: Any) -> None:
        """New goal (x m, y m, yaw rad) in the robot pose's frame; resets the recurrent state.

        An invalid goal clears the current one (the robot stops) and raises ``ValueError``.
        """
        goal, reason = _vector(pose, "goal", MAX_POSITION_M)
        self.reset(estimate_window=False)
        self.clear_route()  # a new goal needs a new plan
        if goal is None:
            self.goal = None
            raise ValueError(reason)
        self.goal = goal

    def clear_goal(self) -> None:
        """Drop the goal (and the route): ``step`` returns stop commands until a new one is set."""
        self.goal = None
        self.clear_route()
        self.reset()

    def set_route(self, poses: Any) -> None:
        """Follow a global planner's route: (x, y) or (x, y, yaw) poses, start to goal.

        The poses are in the robot pose's (odometry) frame, like a ``nav_msgs/Path``; yaw is
        ignored. Call it after ``set_goal`` (which clears the route) and again on every
        replan (``info.route_kind`` says which route the model was trained on: for
        ``replanned``, the path of a planner that replans on the static map plus the robot's
        own sensing, such as Nav2's ``navigate_to_pose_w_replanning_and_recovery``); it keeps
        the recurrent state. Each ``step`` then feeds the model the rest of
        the path after the point nearest the robot, in robot-frame segments, as the simulator
        does. The goal heading still comes from the goal, even if the route ends elsewhere.

        An invalid route (not (K, 2) / (K, 3) numbers, no poses, NaN/Inf, out of range)
        clears the route, makes ``step`` return stop commands until a valid route or a new
        goal is set, and raises ``ValueError``.
        """
        path, reason = _route(poses, MAX_POSITION_M)
        self.path, self.progress = path, 0
        if path is None:
            self.route_error = reason
            raise ValueError(reason)
        self.route_error = None

    def clear_route(self) -> None:
        """Back to the straight line to the goal, from here (also forgets a rejected route)."""
        self.path, self.progress, self.route_error = None, 0, None
        self.line_start, self.line_ended = None, False

    def route_inputs(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The model's ``route`` (S, 4) float32 and ``route_mask`` (S,) bool at ``pose`` (x, y, yaw).

        With a route, first moves its progress to the path point nearest ``pose`` (as the
        simulator's planner does every step); ``step`` calls this once per accepted step.
        """
        pose = np.asarray(pose, dtype=np.float64)
        segments, length = self.info.route_segments, self.info.segment_length_m
        if self.path is None:
            if self.goal is None:
                raise ValueError("no goal: call set_goal first")
            if self.line_start is None:
                self.line_start = pose[:2].copy()
            self.line_ended = self.line_ended or bool(passed_end(pose, self.line_start, self.goal))
            return straight_route(pose, self.goal, segments, length, self.line_ended)
        self.progress = advance(self.path, self.progress, pose)
        return path_segments(self.path, self.progress, pose, segments, length)

    def _stop(self, status: Status, reason: str) -> Command:
        self.prev_action[:] = 0.0  # what the robot is told to do is what the model sees next
        return Command.stop(status, reason)

    def _image(self, rgb: Any) -> tuple[np.ndarray | None, str]:
        hh, ww = self.info.image
        if not isinstance(rgb, np.ndarray):
            return None, f"rgb: expected a numpy array, got {type(rgb).__name__}"
        if rgb.shape != (hh, ww, 3):
            return None, f"rgb: expected shape ({hh}, {ww}, 3), got {rgb.shape}"
        if rgb.dtype == np.uint8:
            return rgb[None], ""
        if rgb.dtype.kind != "f":
            return None, f"rgb: expected uint8 or float in [0, 1], got {rgb.dtype}"
        if not np.isfinite(rgb).all():
            return None, "rgb: contains NaN or Inf"
        if rgb.min() < 0.0 or rgb.max() > 1.0:
            return None, "rgb: float image outside [0, 1]"
        return (rgb * 255.0 + 0.5).astype(np.uint8)[None], ""

    def _stamp(self, stamp: Any) -> tuple[float | None, str]:
        if isinstance(stamp, bool) or not isinstance(stamp, numbers.Real):
            return None, f"stamp: expected seconds as a number, got {type(stamp).__name__}"
        t = float(stamp)
        if not math.isfinite(t):
            return None, "stamp: NaN or Inf"
        if self.last_stamp is not None and t <= self.last_stamp:
            return None, f"stamp: {t:.3f} s is not after the previous step's {self.last_stamp:.3f} s"
        if self.last_stamp is not None and t - self.last_stamp > self.max_jump_s:
            jumped, self._jumped = self._jumped, t
            if jumped is None or not 0.0 < t - jumped <= self.max_gap_s:
                return None, (
                    f"stamp: {t:.3f} s is {t - self.last_stamp:.3g} s after the previous step's "
                    f"(more than max_jump_s {self.max_jump_s:g} s; seconds expected): refused"
                )
            self._jumped = None  # two stamps agree: the time really moved on
        if self.clock is not None:
            age = float(self.clock()) - t
            if age > self.max_age_s:
                return None, f"stale: the inputs are {age:.3f} s old (> {self.max_age_s:g} s)"
        return t, ""

    def step(self, rgb: Any, speed: Any, robot_pose: Any, stamp: Any) -> Command:
        """One control step: camera image, measured body velocity, pose (x, y, yaw), time (s)."""
        try:
            return self._step(rgb, speed, robot_pose, stamp)
        except Exception as err:  # the contract: never raise, stop instead
            self.reset()
            return self._stop(Status.MODEL_ERROR, f"internal error: {type(err).__name__}: {err}")

    def _step(self, rgb: Any, speed: Any, robot_pose: Any, stamp: Any) -> Command:
        if self.goal is None:
            return self._stop(Status.NO_GOAL, "no goal: call set_goal first")
        if self.route_error is not None:
            return self._stop(Status.INVALID_INPUT, f"{self.route_error}; set a valid route or a new goal")
        t, why = self._stamp(stamp)
        if t is None:
            status = Status.STALE if why.startswith("stale") else Status.INVALID_INPUT
            return self._stop(status, why)
        image, why = self._image(rgb)
        if image is None:
            return self._stop(Status.INVALID_INPUT, why)
        vel, why = _vector(speed, "speed", self.speed_bound)
        if vel is None:
            return self._stop(Status.INVALID_INPUT, why)
        pose, why = _vector(robot_pose, "robot_pose", MAX_POSITION_M)
        if pose is None:
            return self._stop(Status.INVALID_INPUT, why)
        if self.last_stamp is not None and t - self.last_stamp > self.max_gap_s:
            gap = t - self.last_stamp
            self.reset()
            self.last_stamp = t
            return self._stop(Status.STALE, f"stale: {gap:.3f} s since the previous step; state reset")
        distance = float(np.hypot(*(self.goal[:2] - pose[:2])))
        route, mask = self.route_inputs(pose)
        rel = float(self.goal[2] - pose[2])
        feeds = {
            "rgb": image,
            "speed": vel.astype(np.float32)[None],
            "route": route[None],
            "route_mask": mask[None],
            "goal_heading": np.array([[math.cos(rel), math.sin(rel)]], dtype=np.float32),
            "prev_action": self.prev_action,
            "h": self.h,
            "z": self.z,
        }
        if self.online is not None and self.estimator is not None:
            ready = self.online.push(self.last_action, vel.astype(np.float32)[None])
            if len(ready):
                (reading,) = self.estimator.run(["features"], {"history": self.online.windows(ready)})
                self.online.add(reading, ready)
            feeds["embedding"] = self.online.embedding()
        elif self.info.embedding is not None:
            feeds["embedding"] = np.asarray([self.info.embedding], dtype=np.float32)
        action, h, z = self.session.run(
            list(STEP_OUTPUTS), {k: v for k, v in feeds.items() if k in self.input_names}
        )
        if not (np.isfinite(action).all() and np.isfinite(h).all() and np.isfinite(z).all()):
            self.reset()
            return self._stop(Status.MODEL_ERROR, "model output is not finite; state reset")
        self.h, self.z, self.last_stamp = h, z, t
        self._jumped = None
        self.last_action = np.asarray(action[:1], dtype=np.float32).copy()
        command = np.clip(action[0], self.low, self.high).astype(np.float32)
        if self.goal_tolerance is not None and distance < self.goal_tolerance:
            return self._stop(Status.GOAL_REACHED, f"goal reached ({distance:.2f} m)")
        self.prev_action = command[None].copy()
        return Command(float(command[0]), float(command[1]), float(command[2]))
