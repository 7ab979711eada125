"""Random robot bodies: seeded embodiments within documented ranges, and the physical features.

A generalist that should work on robots it has never seen has to be trained on more bodies
than the five shipped ones. ``sample_body`` draws one valid ``Embodiment`` of a kind
(wheeled, humanoid, quadruped) with every parameter uniform in ``BODY_RANGES[kind]``;
``sample_bodies`` draws many, optionally keeping a minimum distance from robots that must
stay unseen (leave-one-out). Every body is writable as robot YAML (``save_body``) and loads
back through ``load_embodiment``.

The physical embedding's features (``physical_features``) are normalised by these ranges,
not by the robots a generalist was trained on: feature ``f`` maps ``[lo_f, hi_f]`` (its
extent over all kinds) to ``[0, 1]``, so adding a robot to training never moves another
robot's embedding. The shipped robots lie inside the ranges of their kind
(``tests/sim/test_bodies.py``); a value beyond them (a fall threshold of ``.inf``, a robot
bigger than any drawn) reads as the range's end.

    from compass.sim.bodies import sample_bodies
    bodies = sample_bodies(16, seed=0)        # 16 Embodiment objects, kinds in turn
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from compass.config import save_yaml
from compass.sim.embodiments import CameraMount, Embodiment, Footprint, LocomotionParams, VelocityLimits

KINDS = ("wheeled", "humanoid", "quadruped")
"""The body kinds the generator draws."""


@dataclass(frozen=True)
class Span:
    """A closed interval ``[lo, hi]`` a parameter is drawn from (uniformly)."""

    lo: float
    hi: float

    def draw(self, rng: np.random.Generator) -> float:
        """One uniform draw, rounded to 3 decimals (readable YAML)."""
        return round(float(rng.uniform(self.lo, self.hi)), 3)

    def __contains__(self, x: float) -> bool:
        return self.lo - 1e-9 <= x <= self.hi + 1e-9


def _s(lo: float, hi: float) -> Span:
    return Span(lo, hi)


BODY_RANGES: dict[str, dict[str, Span]] = {
    "wheeled": {
        # a small delivery robot to a tall service robot; a laggy wheelchair-like base
        "height": _s(0.3, 1.8),
        "circle_radius": _s(0.15, 0.45),
        "box_length": _s(0.4, 1.2),
        "box_width": _s(0.3, 0.8),
        "camera_height_frac": _s(0.45, 1.0),
        "camera_forward": _s(0.0, 0.4),
        "camera_pitch_deg": _s(0.0, 15.0),
        "vx_max": _s(0.5, 2.5),
        "vy_max": _s(0.0, 0.0),  # differential drive; holonomic bodies: HOLONOMIC_VY
        "wz_max": _s(0.6, 2.0),
        "vx_min": _s(-0.5, 0.0),
        "lag_tau": _s(0.0, 0.6),
        "accel_limit": _s(0.8, 6.0),
        "ang_accel_limit": _s(1.5, 8.0),
        "command_delay_steps": _s(0, 3),
        "tracking_noise": _s(0.0, 0.06),
    },
    "humanoid": {
        "height": _s(1.0, 2.0),
        "circle_radius": _s(0.18, 0.36),
        # a walking body seen from above: wider (shoulders, hips) than deep (chest to back);
        # Unitree H1 is 0.57 x 0.22 m, G1 0.45 x 0.20 m
        "box_length": _s(0.15, 0.32),
        "box_width": _s(0.36, 0.75),
        "camera_height_frac": _s(0.6, 0.95),
        "camera_forward": _s(0.0, 0.2),
        "camera_pitch_deg": _s(5.0, 15.0),
        "vx_max": _s(0.4, 1.5),
        "vy_max": _s(0.1, 0.6),
        "wz_max": _s(0.5, 1.5),
        "vx_min": _s(-0.4, -0.1),
        "lag_tau": _s(0.2, 0.6),
        "accel_limit": _s(0.8, 2.5),
        "ang_accel_limit": _s(2.0, 4.0),
        "command_delay_steps": _s(0, 3),
        "tracking_noise": _s(0.04, 0.1),
        "gait_frequency": _s(1.4, 2.4),
        "bob_amplitude": _s(0.01, 0.04),
        "sway_amplitude": _s(0.01, 0.05),
        "yaw_wobble": _s(0.01, 0.06),
        "max_brake_decel": _s(1.2, 3.0),
        "max_lateral_accel": _s(0.6, 1.5),
        "max_centripetal": _s(0.5, 1.4),
    },
    "quadruped": {
        "height": _s(0.3, 0.9),
        "box_length": _s(0.4, 1.2),
        "box_width": _s(0.25, 0.6),
        "camera_height_frac": _s(0.7, 1.3),
        "camera_forward": _s(0.1, 0.5),
        "camera_pitch_deg": _s(0.0, 15.0),
        "vx_max": _s(0.6, 3.0),
        "vy_max": _s(0.2, 0.8),
        "wz_max": _s(0.8, 2.5),
        "vx_min": _s(-0.6, -0.2),
        "lag_tau": _s(0.05, 0.3),
        "accel_limit": _s(1.5, 5.0),
        "ang_accel_limit": _s(2.0, 6.0),
        "command_delay_steps": _s(0, 2),
        "tracking_noise": _s(0.02, 0.08),
        "gait_frequency": _s(2.0, 4.0),
        "bob_amplitude": _s(0.005, 0.03),
        "sway_amplitude": _s(0.005, 0.02),
        "yaw_wobble": _s(0.01, 0.03),
        "max_brake_decel": _s(2.5, 6.0),
        "max_lateral_accel": _s(1.2, 3.0),
        "max_centripetal": _s(1.0, 2.5),
    },
}
"""Per kind, the interval each parameter is drawn from. Camera height is a fraction of the
body height (a quadruped's head camera may sit above its back). A wheeled or quadruped box is
longer than it is wide: its width is drawn from ``[box_width.lo, min(box_width.hi, length)]``.
A humanoid box is wider than it is long (``box_width.lo >= box_length.hi``): its width is
drawn from the whole range. The camera's forward offset is cut to half the body's length."""

BOX_SHARE = {"wheeled": 0.5, "humanoid": 0.75, "quadruped": 1.0}
"""Per kind, the share of bodies with a box footprint (the rest are round)."""
HOLONOMIC_SHARE = 0.3
"""Share of wheeled bodies that are holonomic (vy_max drawn from ``HOLONOMIC_VY``)."""
HOLONOMIC_VY = _s(0.3, 1.0)

FEATURES = (
    "height",
    "inscribed_radius",
    "circumscribed_radius",
    "camera_height",
    "vx_max",
    "vy_max",
    "wz_max",
    "lag_tau",
    "accel_limit",
    "command_delay_steps",
    "can_fall",
    "max_brake_decel",
    "max_lateral_accel",
    "max_centripetal",
    "tracking_noise",
    "gait_amplitude",
)
"""The physical embedding's features, in order (``gait_amplitude`` = bob + sway)."""


def _raw_features(emb: Embodiment) -> list[float]:
    loc, lim, fp = emb.locomotion, emb.limits, emb.footprint
    return [
        emb.height,
        fp.inscribed_radius,
        fp.circumscribed_radius,
        emb.camera.height,
        lim.vx_max,
        lim.vy_max,
        lim.wz_max,
        loc.lag_tau,
        loc.accel_limit,
        float(loc.command_delay_steps),
        float(loc.can_fall),
        loc.max_brake_decel,
        loc.max_lateral_accel,
        loc.max_centripetal,
        loc.tracking_noise,
        loc.bob_amplitude + loc.sway_amplitude,
    ]


def _shapes(kind: str) -> tuple[str, ...]:
    r = BODY_RANGES[kind]
    return tuple(s for s, key in (("circle", "circle_radius"), ("box", "box_length")) if key in r)


def _corner(kind: str, shape: str, high: bool) -> Embodiment:
    """The body of ``kind`` and footprint ``shape`` with every parameter at its low or high end.

    Every feature grows with the parameters it is made of, so the corners bound it.
    """
    r = BODY_RANGES[kind]

    def at(name: str) -> float:
        return r[name].hi if high else r[name].lo

    if shape == "circle":
        fp = Footprint("circle", radius=at("circle_radius"))
    else:
        fp = Footprint("box", length=at("box_length"), width=at("box_width"))
    vy = (HOLONOMIC_VY.hi if high else at("vy_max")) if kind == "wheeled" else at("vy_max")
    falls = "max_brake_decel" in r
    return Embodiment(
        name=f"{kind}_{shape}_{'high' if high else 'low'}",
        kind=kind,  # type: ignore[arg-type]
        height=at("height"),
        footprint=fp,
        camera=CameraMount(height=min(at("height") * at("camera_height_frac"), at("height") + 0.5)),
        limits=VelocityLimits(vx_max=at("vx_max"), vy_max=vy, wz_max=at("wz_max")),
        locomotion=LocomotionParams(
            lag_tau=at("lag_tau"),
            accel_limit=at("accel_limit"),
            command_delay_steps=int(at("command_delay_steps")),
            tracking_noise=at("tracking_noise"),
            bob_amplitude=at("bob_amplitude") if "bob_amplitude" in r else 0.0,
            sway_amplitude=at("sway_amplitude") if "sway_amplitude" in r else 0.0,
            can_fall=falls,
            max_brake_decel=at("max_brake_decel") if falls else math.inf,
            max_lateral_accel=at("max_lateral_accel") if falls else math.inf,
            max_centripetal=at("max_centripetal") if falls else math.inf,
        ),
    )


def _feature_bounds() -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) per feature over every kind's corners; infinite thresholds are left out."""
    rows = np.array(
        [_raw_features(_corner(k, s, hi)) for k in KINDS for s in _shapes(k) for hi in (False, True)]
    )
    finite = np.where(np.isfinite(rows), rows, np.nan)
    return np.nanmin(finite, axis=0), np.nanmax(finite, axis=0)


FEATURE_LO, FEATURE_HI = _feature_bounds()
"""Each feature's extent over ``BODY_RANGES`` (all kinds): the embedding's fixed normalisation."""

FEATURE_NORM = "body-ranges-v2"
"""Names the normalisation above; a physical-embedding generalist stores it in its metadata
and one trained with another normalisation is refused (change it with ``BODY_RANGES``)."""


def physical_features(emb: Embodiment) -> list[float]:
    """The 16 physical features of a robot, each mapped from its range to [0, 1].

    A value beyond the generator's ranges (a user's robot; the defaults "no acceleration
    limit", "never falls") reads as the range's end, so the embedding stays in [0, 1]
    where the generalist was trained instead of extrapolating.
    """
    raw = np.clip(np.array(_raw_features(emb), dtype=np.float64), FEATURE_LO, FEATURE_HI)
    return [float(v) for v in (raw - FEATURE_LO) / (FEATURE_HI - FEATURE_LO)]


ALLOW_OUTSIDE_ENV = "COMPASS_ALLOW_OUTSIDE_RANGES"
"""Set (``compass --allow-outside-ranges``): a robot YAML beyond its kind's ranges loads with
a warning instead of being refused."""


PARAMETER_FIELDS: dict[str, str] = {
    "height": "height",
    "circle_radius": "footprint.radius",
    "box_length": "footprint.length",
    "box_width": "footprint.width",
    "camera_height_frac": "camera.height / height",
    "camera_forward": "camera.forward",
    "camera_pitch_deg": "camera.pitch_deg",
    **{k: f"limits.{k}" for k in ("vx_max", "vy_max", "wz_max", "vx_min")},
    **{
        k: f"locomotion.{k}"
        for k in (
            "lag_tau",
            "accel_limit",
            "ang_accel_limit",
            "command_delay_steps",
            "tracking_noise",
            "gait_frequency",
            "bob_amplitude",
            "sway_amplitude",
            "yaw_wobble",
            "max_brake_decel",
            "max_lateral_accel",
            "max_centripetal",
        )
    },
}
"""Each ``BODY_RANGES`` parameter's field in a robot YAML."""


def body_parameters(emb: Embodiment) -> dict[str, float]:
    """A body's parameters under their ``BODY_RANGES`` names (footprint keys by its shape)."""
    loc, lim, fp = emb.locomotion, emb.limits, emb.footprint
    out = {"height": emb.height, "camera_height_frac": emb.camera.height / emb.height}
    if fp.shape == "circle":
        out["circle_radius"] = fp.radius
    else:
        out["box_length"], out["box_width"] = fp.length, fp.width
    out |= {"camera_forward": emb.camera.forward, "camera_pitch_deg": emb.camera.pitch_deg}
    out |= {k: getattr(lim, k) for k in ("vx_max", "vy_max", "wz_max", "vx_min")}
    return out | {
        k: float(getattr(loc, k)) for k, f in PARAMETER_FIELDS.items() if f.startswith("locomotion.")
    }


def outside_ranges(emb: Embodiment, stated: Callable[[str], bool] | None = None) -> list[str]:
    """Each parameter of ``emb`` beyond its kind's ``BODY_RANGES``, one message each.

    A message reads ``field = value outside the <kind> range [lo, hi]``; none: inside, or a
    kind without ranges. ``stated`` (a YAML field -> whether the file gives it) leaves out
    the fields a file does not give: their defaults ("tracks perfectly", "never falls") are
    what the embedding reads as a range's end.
    """
    ranges = BODY_RANGES.get(emb.kind)
    if ranges is None:
        return []
    bad = []
    for key, value in body_parameters(emb).items():
        span, name = ranges.get(key), PARAMETER_FIELDS[key]
        if span is None or (stated is not None and not stated(name.split(" ")[0])):
            continue
        if key == "vy_max" and emb.kind == "wheeled" and value > 0:
            span = HOLONOMIC_VY  # a holonomic wheeled body
        if value not in span:
            bad.append(f"{name} = {value:g} outside the {emb.kind} range [{span.lo:g}, {span.hi:g}]")
    return bad


def body_distance(a: Embodiment, b: Embodiment) -> float:
    """Euclidean distance of two robots' normalised physical features."""
    return float(np.linalg.norm(np.subtract(physical_features(a), physical_features(b))))


def sample_body(rng: np.random.Generator, kind: str, name: str) -> Embodiment:
    """One random, valid body of ``kind`` named ``name``."""
    if kind not in BODY_RANGES:
        raise ValueError(f"unknown body kind '{kind}' (known: {', '.join(KINDS)})")
    r = BODY_RANGES[kind]
    height = r["height"].draw(rng)
    share = BOX_SHARE[kind]
    if share < 1.0 and rng.random() >= share:
        fp = Footprint("circle", radius=r["circle_radius"].draw(rng))
        length = 2 * fp.radius
    else:
        length = r["box_length"].draw(rng)
        widths = r["box_width"]
        if widths.lo < r["box_length"].hi:  # longer than wide: no wider than long
            widths = Span(widths.lo, min(widths.hi, length))
        fp = Footprint("box", length=length, width=widths.draw(rng))
    vy = r["vy_max"].draw(rng)
    if kind == "wheeled" and rng.random() < HOLONOMIC_SHARE:
        vy = HOLONOMIC_VY.draw(rng)
    cam_height = min(round(height * r["camera_height_frac"].draw(rng), 3), round(height + 0.5, 3))
    camera = CameraMount(
        height=cam_height,
        forward=min(r["camera_forward"].draw(rng), math.floor(500 * length) / 1000),
        pitch_deg=r["camera_pitch_deg"].draw(rng),
    )
    limits = VelocityLimits(
        vx_max=r["vx_max"].draw(rng), vy_max=vy, wz_max=r["wz_max"].draw(rng), vx_min=r["vx_min"].draw(rng)
    )
    falls = "max_brake_decel" in r
    gait = {
        key: r[key].draw(rng) if key in r else 0.0
        for key in ("gait_frequency", "bob_amplitude", "sway_amplitude", "yaw_wobble")
    }
    thresholds = {
        key: r[key].draw(rng) if falls else math.inf
        for key in ("max_brake_decel", "max_lateral_accel", "max_centripetal")
    }
    delay = r["command_delay_steps"]
    locomotion = LocomotionParams(
        lag_tau=r["lag_tau"].draw(rng),
        accel_limit=r["accel_limit"].draw(rng),
        ang_accel_limit=r["ang_accel_limit"].draw(rng),
        command_delay_steps=int(rng.integers(int(delay.lo), int(delay.hi) + 1)),
        tracking_noise=r["tracking_noise"].draw(rng),
        can_fall=falls,
        **gait,
        **thresholds,
    )
    return Embodiment(
        name=name,
        kind=kind,  # type: ignore[arg-type]
        height=height,
        footprint=fp,
        camera=camera,
        limits=limits,
        locomotion=locomotion,
        description=f"random {kind} body (compass.sim.bodies)",
    )


def sample_bodies(
    n: int,
    seed: int = 0,
    kinds: Sequence[str] = KINDS,
    exclude: Sequence[Embodiment] = (),
    min_distance: float = 0.0,
    max_tries: int = 1000,
) -> list[Embodiment]:
    """``n`` bodies, kinds in turn, named ``<kind>_<seed>_<i>``; the same seed gives the same bodies.

    A body within ``min_distance`` (``body_distance``) of a robot in ``exclude`` is redrawn,
    so a left-out robot has no near twin among them.
    """
    if n < 0 or not min_distance >= 0 or max_tries < 1:
        raise ValueError(
            f"need n >= 0, min_distance >= 0 and max_tries >= 1 (got {n}, {min_distance}, {max_tries})"
        )
    if not kinds or set(kinds) - set(KINDS):
        raise ValueError(f"kinds must be a non-empty list of {', '.join(KINDS)}, got {list(kinds)}")
    rng = np.random.default_rng(seed)
    bodies: list[Embodiment] = []
    for i in range(n):
        kind = kinds[i % len(kinds)]
        for _ in range(max_tries):
            body = sample_body(rng, kind, f"{kind}_{seed}_{i:03d}")
            if all(body_distance(body, e) >= min_distance for e in exclude):
                break
        else:
            raise ValueError(
                f"no {kind} body at least {min_distance} from {[e.name for e in exclude]} in {max_tries} draws"
            )
        bodies.append(body)
    return bodies


def save_body(body: Embodiment, folder: str | Path) -> Path:
    """Write ``body`` as ``<folder>/<name>.yaml`` (loads back with ``load_embodiment``)."""
    path = Path(folder) / f"{body.name}.yaml"
    save_yaml(body, path)
    return path
