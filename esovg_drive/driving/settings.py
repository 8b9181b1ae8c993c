"""The driving stages' settings: one frozen dataclass per stage, the only place defaults live.

An agent preset's tables (``[perception]``, ``[prediction]``, ``[targets]``, ``[planning]``,
``[tracking]``, ``[speed]``) fill these; a key left out keeps the default given here.
Lengths in metres, angles in degrees, times in seconds. Each field states its range; a value
outside it raises :class:`SettingError` naming the field. Standard library only, so that
presets load without numpy or shapely.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

#: Planning methods (``esovg_drive.planner.METHODS``) and C-space footprints
#: (``esovg_drive.cspace.FOOTPRINTS``), repeated here to keep this module light; a test
#: checks that they agree.
METHODS = ("esovg", "esovg-add", "vg")
FOOTPRINTS = ("exact", "aligned", "auto")


class SettingError(ValueError):
    """A setting outside its range: ``key`` is the field, ``reason`` what is wrong."""

    def __init__(self, key: str, reason: str) -> None:
        super().__init__(f"{key}: {reason}")
        self.key = key
        self.reason = reason

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.key, self.reason))


def _num(default: float, bounds: str, doc: str) -> Any:
    """A float field in ``bounds``, written as an interval such as ``"(0, 90)"``."""
    return field(default=default, metadata={"bounds": bounds, "doc": doc})


def _int(default: int, bounds: str, doc: str) -> Any:
    return field(default=default, metadata={"bounds": bounds, "integer": True, "doc": doc})


def _choice(default: str, choices: tuple[str, ...], doc: str) -> Any:
    return field(default=default, metadata={"choices": choices, "doc": doc})


def _check_number(key: str, value: Any, bounds: str, integer: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SettingError(key, f"expected a number, got {value!r}")
    if integer and not isinstance(value, int):
        raise SettingError(key, f"expected an integer, got {value!r}")
    number = float(value) if abs(value) < 1e308 else math.copysign(math.inf, value)
    if not math.isfinite(number):
        raise SettingError(key, f"must be finite, got {value!r}")
    lo_text, hi_text = bounds[1:-1].split(",")
    lo, hi = float(lo_text), float(hi_text)
    low_ok = number > lo if bounds[0] == "(" else number >= lo
    high_ok = number < hi if bounds[-1] == ")" else number <= hi
    if not (low_ok and high_ok):
        raise SettingError(key, f"must lie in {bounds}, got {value!r}")
    return number


def check_fields(settings: Any) -> None:
    """Check every field of ``settings`` against its metadata; floats are stored as floats."""
    for item in fields(settings):
        value = getattr(settings, item.name)
        if "choices" in item.metadata:
            choices = item.metadata["choices"]
            if not isinstance(value, str) or value not in choices:
                names = ", ".join(repr(c) for c in choices)
                raise SettingError(item.name, f"expected one of {names}, got {value!r}")
        elif "bounds" in item.metadata:
            integer = bool(item.metadata.get("integer"))
            number = _check_number(item.name, value, item.metadata["bounds"], integer)
            object.__setattr__(settings, item.name, int(value) if integer else number)


class _Checked:
    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class PerceptionSettings(_Checked):
    """The scene around the ego: which vehicles, how grown, and which part of the road."""

    safety_margin_m: float = _num(
        0.3, "[0, inf)", "Every other vehicle's footprint grows by this beyond the ego's half size."
    )
    footprint: str = _choice(
        "auto",
        FOOTPRINTS,
        '``"exact"``: the Minkowski sum at the ego\'s heading; ``"aligned"``: the ego\'s bounding '
        "box in each other vehicle's frame (conservative, half the vertices); ``\"auto\"``: "
        "aligned where that exceeds the exact sum by at most ``aligned_excess_m``, else exact.",
    )
    aligned_excess_m: float = _num(
        0.1,
        "[0, inf)",
        'With ``footprint = "auto"``, how far an aligned polygon may reach beyond the exact one.',
    )
    road_margin_m: float = _num(
        0.8,
        "[0, inf)",
        "The road is shrunk by half the ego's width plus this (room for a car's corners when it is"
        " not parallel to the road's edge).",
    )
    keep_out_margin_m: float = _num(
        0.2,
        "[0, inf)",
        "The ego keeps half its width plus this off the lanes the map says it keeps off (those"
        " running against its route beside it: the other side of the road).",
    )
    window_margin_m: float = _num(
        30.0,
        "[0, inf)",
        "Vehicles and road are taken within the target horizon plus this of the ego.",
    )
    sensor_range_m: float = _num(
        250.0,
        "(0, inf)",
        "Other vehicles farther than this are not seen (a radar's reach); those nearer that come"
        " the other way are checked against a lane shared with oncoming traffic.",
    )
    region_cell_m: float = _num(
        25.0,
        "(0, inf)",
        "The road window snaps to a grid of this step, so one clipped region serves while the ego "
        "stays in a cell.",
    )


@dataclass(frozen=True)
class PredictionSettings(_Checked):
    """Other vehicles' future: swept footprints for planning, lane forecasts for yielding."""

    sweep_horizon_s: float = _num(
        1.0,
        "[0, inf)",
        "Footprints are swept along the velocity relative to the ego over this time.",
    )
    unswept_angle_deg: float = _num(
        45.0,
        "[0, 180]",
        "Vehicles heading more than this off the ego's cross its way: not swept (a straight sweep "
        "across a curve would wall off the road), forecast along their lanes instead.",
    )
    oncoming_horizon_s: float = _num(
        5.0,
        "[0, inf)",
        "Vehicles coming the other way (heading more than ``180 - unswept_angle_deg`` off) are"
        " swept along their velocity relative to the ego over this time, to judge a lane shared"
        " with them (the time an overtake may take to be called off).",
    )
    lane_horizon_s: float = _num(
        3.0,
        "(0, inf)",
        "Forecasts along the lanes (every branch a vehicle could take) reach this far.",
    )
    lane_steps: int = _int(
        12, "[1, 1000]", "Forecast instants, evenly spaced up to ``lane_horizon_s``."
    )
    standing_speed_mps: float = _num(
        0.5, "[0, inf)", "Vehicles and objects this slow or slower are standing."
    )
    standing_heading_slack_deg: float = _num(
        0.0,
        "[0, 90)",
        "A standing obstacle's polygon holds the ego turned by up to this either way (the ego "
        "turns as it steers round it, and the C-space is of its present heading).",
    )


@dataclass(frozen=True)
class TargetSettings(_Checked):
    """The target points Tp: route lanes ahead, pulled back to short of what blocks them."""

    horizon_m: float = _num(60.0, "(0, inf)", "Distance of the target point ahead along the route.")
    min_horizon_m: float = _num(
        15.0,
        "(0, inf)",
        "Another lane is a candidate only with this much free ahead (<= ``horizon_m``).",
    )
    min_free_m: float = _num(
        2.0, "(0, inf)", "The ego's own lane behind a leader is a candidate down to this much free."
    )
    clearance_m: float = _num(
        1.0, "[0, inf)", "A target stops this far short of the first obstacle in its lane."
    )
    lane_change_cost_m: float = _num(2.0, "[0, inf)", "Extra length charged per lane changed.")
    cross_clear_m: float = _num(
        0.0,
        "[0, inf)",
        "A lane two or more over is a candidate only if no moving vehicle is on the lanes between"
        " within this far ahead of abreast of the ego (0: abreast; a path across them would cut"
        " in front of a car beside).",
    )
    route_lane_cost_m: float = _num(
        5.0,
        "[0, inf)",
        "Extra length charged per lane still to change from the target's to keep to the route"
        " (more than ``lane_change_cost_m``: the ego moves towards an exit ramp when it can).",
    )
    route_change_m: float = _num(
        80.0,
        "(0, inf)",
        "Road a lane change takes: lanes still to change that need more than what is left"
        " before they are due are charged ``2 horizon_m`` more each.",
    )
    oncoming_cost_m: float = _num(
        10.0,
        "[0, inf)",
        "Extra length charged for a target in a lane shared with oncoming traffic (the ego keeps"
        " to its own lane unless that lane is held up).",
    )
    max_lane_offset: int = _int(
        2,
        "[0, 100]",
        "Candidate lanes: the ego's and up to this many to either side (a free lane two over "
        "is reached across a blocked one).",
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.min_horizon_m > self.horizon_m:
            raise SettingError(
                "min_horizon_m",
                f"must be <= horizon_m ({self.horizon_m}), got {self.min_horizon_m}",
            )


@dataclass(frozen=True)
class PlanningSettings(_Checked):
    """ESOVG (or the full VG) to each target; in a region with many vertices, over the
    corners near the way first."""

    method: str = _choice(
        "esovg",
        METHODS,
        '``"esovg"`` (the paper\'s), ``"esovg-add"`` or ``"vg"`` (the full visibility graph).',
    )
    rho_deg: float = _num(20.0, "(0, 90)", "Initial opening angle of the equilateral space.")
    rho_step_deg: float = _num(5.0, "(0, inf)", "Widening step of the opening angle.")
    clip_min_vertices: int = _int(
        60,
        "[0, 1000000000]",
        "In regions with more vertices a plan first keeps only the graph's corners within "
        "an ellipse around start and goal (the planner's ``length_hint``).",
    )
    clip_detour: float = _num(
        1.25,
        "[1, inf)",
        "The ellipse's string is this times the start-goal distance plus ``clip_slack_m``.",
    )
    clip_slack_m: float = _num(10.0, "[0, inf)", "Slack added to the ellipse's string.")


@dataclass(frozen=True)
class TrackingSettings(_Checked):
    """Rear-axle pure pursuit on the path, never cutting a corner."""

    lookahead_gain_s: float = _num(
        0.6, "[0, inf)", "Look-ahead = gain x speed + ``lookahead_min_m``."
    )
    lookahead_min_m: float = _num(6.0, "(0, inf)", "Look-ahead distance at standstill.")
    lookahead_floor_m: float = _num(
        4.0,
        "(0, inf)",
        "Where the chord would leave the road, the look-ahead shrinks down to this.",
    )
    lookahead_shrink: float = _num(0.7, "(0, 1)", "Factor of each shrinking step.")
    wheelbase_m: float = _num(
        5.0, "(0, inf)", "The ego's wheelbase (highway-env's kinematic vehicle: its length)."
    )


@dataclass(frozen=True)
class SpeedSettings(_Checked):
    """IDM on what the path meets (leader, traffic to yield to), held to the curves ahead."""

    target_speed_mps: float = _num(25.0, "(0, inf)", "Desired speed on a free road.")
    max_accel_mps2: float = _num(3.0, "(0, inf)", "IDM's maximum acceleration, and the command's.")
    comfortable_decel_mps2: float = _num(
        5.0, "(0, inf)", "IDM's comfortable deceleration; also the braking assumed before curves."
    )
    max_decel_mps2: float = _num(
        5.0, "(0, inf)", "Hardest braking of the command (highway-env's action allows 5)."
    )
    time_headway_s: float = _num(1.5, "[0, inf)", "IDM's desired time gap to the leader.")
    min_gap_m: float = _num(5.0, "[0, inf)", "Bumper-to-bumper gap kept at standstill.")
    max_lateral_accel_mps2: float = _num(
        4.0,
        "(0, inf)",
        "Speed times yaw rate is held to this: on the lane's and the path's curves ahead, and on "
        "the curvature that the steering command asks for.",
    )
    curve_preview_m: float = _num(
        20.0, "[0, inf)", "Curves are looked at within the braking distance plus this."
    )
    min_curve_speed_mps: float = _num(
        1.0, "(0, inf)", "A curve never holds the desired speed below this."
    )
    no_path_decel_mps2: float = _num(
        1.0,
        "[0, inf)",
        "With no path the ego brakes at least this much, harder where IDM needs it.",
    )
    moving_speed_mps: float = _num(
        0.5, "[0, inf)", "Vehicles slower than this are standing: leaders, not traffic to yield to."
    )
    crossing_angle_deg: float = _num(
        20.0,
        "[0, 180]",
        "Moving vehicles heading more than this off the ego's are crossing traffic.",
    )
    yield_min_speed_mps: float = _num(
        5.0,
        "[0, inf)",
        "The ego is assumed to go on at least this fast when checking whom to yield to (a waiting "
        'ego asks "may I go now?").',
    )
    yield_time_gap_s: float = _num(
        1.0,
        "[0, inf)",
        "Crossing traffic is yielded to when the ego's box, forecast along its path, would meet "
        "the other's within this time of it (0: only at the same instant).",
    )
    zone_step_m: float = _num(
        0.1,
        "(0, inf)",
        "Where the conflict zone of crossing traffic begins along the path is found to this.",
    )
    junction_clearance_m: float = _num(
        0.5,
        "[0, inf)",
        "The ego's centre within half its width plus this of the lanes that cross or join its "
        "route is in a junction; it gives way to crossing traffic before that (a stop line).",
    )
    junction_horizon_s: float = _num(
        8.0,
        "(0, inf)",
        "Ahead of a junction, crossing traffic is forecast until the ego would be through it,"
        " but at most this long (the lane forecasts' own reach when that is longer; traffic"
        " beside the ego keeps that reach).",
    )
    beside_min_offset_m: float = _num(
        2.0,
        "[0, inf)",
        "Vehicles beside the ego (another lane, yielded to): at least this far to its side.",
    )
    beside_behind_m: float = _num(
        15.0, "[0, inf)", "Vehicles beside the ego: from this far behind it."
    )
    beside_ahead_m: float = _num(
        5.0, "[0, inf)", "Vehicles beside the ego: up to this far ahead of it."
    )


#: Stage name (the preset's table) -> its settings class, in pipeline order.
STAGES: dict[str, type[Any]] = {
    "perception": PerceptionSettings,
    "prediction": PredictionSettings,
    "targets": TargetSettings,
    "planning": PlanningSettings,
    "tracking": TrackingSettings,
    "speed": SpeedSettings,
}


@dataclass(frozen=True)
class AgentSettings:
    """Every stage's settings."""

    perception: PerceptionSettings = field(default_factory=PerceptionSettings)
    prediction: PredictionSettings = field(default_factory=PredictionSettings)
    targets: TargetSettings = field(default_factory=TargetSettings)
    planning: PlanningSettings = field(default_factory=PlanningSettings)
    tracking: TrackingSettings = field(default_factory=TrackingSettings)
    speed: SpeedSettings = field(default_factory=SpeedSettings)

    def __post_init__(self) -> None:
        for name, cls in STAGES.items():
            if not isinstance(getattr(self, name), cls):
                raise SettingError(name, f"expected {cls.__name__}, got {getattr(self, name)!r}")

    def as_dict(self) -> dict[str, dict[str, Any]]:
        """``{stage: {key: value}}``, JSON-ready."""
        return {
            name: {f.name: getattr(getattr(self, name), f.name) for f in fields(cls)}
            for name, cls in STAGES.items()
        }


def markdown_table() -> str:
    """Every setting of every stage as a markdown table: key, default, range, meaning (the
    reference in ``docs/agent.md`` is this text)."""
    lines = ["| key | default | range | meaning |", "|---|---|---|---|"]
    for stage, cls in STAGES.items():
        for item in fields(cls):
            meta = item.metadata
            allowed = meta.get("bounds") or " / ".join(f"`{c}`" for c in meta["choices"])
            default = (
                f"`{item.default!r}`" if isinstance(item.default, str) else f"{item.default:g}"
            )
            lines.append(f"| `{stage}.{item.name}` | {default} | {allowed} | {meta['doc']} |")
    return "\n".join(lines)
