"""Structured service requests on a standard type: the argument lists of /grasp/reset,
/grasp/disturb and /grasp/lift_test, their validation, and the few names the node stack adds.

Why `rcl_interfaces/srv/SetParameters` as a typed argument list
---------------------------------------------------------------
common_interfaces has no service with a structured request: std_srvs/Trigger and SetBool carry
no arguments (or one bool), and stuffing JSON into a string field gives up the types, shell
completion and introspection. A custom `.srv` would need a rosidl interface package, i.e. an
ament_cmake build of generated C and Python code, which from the pip-installed ROS wheels used
here is a fragile CMake setup (and a compiled artefact to keep in step on every machine).
SetParameters is standard, installed everywhere, shown by every tool, and already *is* a typed
list of named values: each request parameter is one named argument (bool, int, double, string
or arrays of them), e.g. for /grasp/disturb

    kind = "push", vector = [0.0, 1.25, 0.0], duration = 0.2

and its response's `results` holds exactly one SetParametersResult: `successful`, and `reason`
= the JSON of the result when successful, or one line naming the offending argument when not.
A failed request changes nothing. From a full ROS install:

    ros2 service call /grasp/disturb rcl_interfaces/srv/SetParameters \
      "{parameters: [{name: kind, value: {type: 4, string_value: push}},
                     {name: vector, value: {type: 8, double_array_value: [0.0, 1.25, 0.0]}}]}"

(or `inject_disturbance push 0 1.25 0`). With `within` a push is armed instead of applied: the
answer comes at once (`armed: true`) and the simulator fires it at the end of the first control
period whose hand is within that distance of the object (`within = 0.02`: the trial runner's
reactive push, at the same control step), or at `latest` s of the episode; /grasp/contact_state
then carries it as `disturbance` (its time, world vector and the distance it fired at). A reset
or the lift test discards a push still armed. /grasp/step has no arguments: std_srvs/Trigger.

Everything down to "message helpers" is pure Python (no ROS import), so it is unit-tested
without a ROS graph; the helpers below import rcl_interfaces only when called.

Units: SI (m, m/s, N, s, rad), world frame (REP 103) unless an argument says otherwise;
quaternions w, x, y, z as in MuJoCo.
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from grasp_msgs_py import contract

# names defined in the contract, re-exported for the nodes
OBJECT_INFO, CONTACT_STATE, STATS = contract.OBJECT_INFO, contract.CONTACT_STATE, contract.STATS
SERVICE_TYPES = contract.SERVICE_TYPES

# --- limits of the arguments -----------------------------------------------------------------
X_RANGE = (-0.1, 0.8)  # m: object placements the cameras see and the wrist can reach
Y_RANGE = (-0.5, 0.5)
MAX_OBJECT_SPEED = 1.0  # m/s: initial sliding or carried speed
MAX_PUSH = 5.0  # m/s: velocity change of a push
MAX_FORCE = 100.0  # N
MAX_DURATION = 5.0  # s
TELEPORT_BOX = ((-0.5, 1.0), (-0.8, 0.8), (0.0, 1.0))  # m, x, y, z of the object's body origin
# Object motions and episode starts: the one definition of their names, for the simulator, the
# learning environment and the trial runner (whose tasks, grasp_learning.trial.TASKS, are built
# from them) as for this service.
STATIC, SLIDE, CARRIED = "static", "slide", "carried"
MOTIONS = (STATIC, SLIDE, CARRIED)
NORMAL, CLOSE_FINGERS, SHALLOW_GRASP = "normal", "close_fingers", "shallow_grasp"
KEY_STARTS = (CLOSE_FINGERS, SHALLOW_GRASP)  # the paper's key initial states (III-F)
INITIAL_STATES = (NORMAL, *KEY_STARTS)
DISTURB_KINDS = ("push", "force", "teleport")
FRAMES = ("world", "palm")  # of a disturbance's vector
MAX_WITHIN = 0.5  # m: the largest trigger distance of an armed push
# The reactive task's push (the trial runner's, the demo's and the node tests' armed push): a
# horizontal velocity change once the hand's key points are this close to the object's surface.
REACTIVE_DISTANCE = 0.02  # m
REACTIVE_SPEED = 1.25  # m/s
LIFT_TEST_S = 10.0  # s of sim time a lift (or shake) test takes, from the start of the rise
SHAKE_FORCE = 12.0  # N on the object's centre of mass in the shake test, redrawn ...
SHAKE_PERIOD = 0.3  # s: ... every this long, in a uniform direction on the sphere
LIFT_TESTS = ("lift", "shake")
MESH_SUFFIXES = (".stl", ".obj")  # the mesh files grasp_sim_node.objects reads (one definition)


class RequestError(ValueError):
    """A request the service refuses: the message says which argument and why."""


_REQUIRED = object()


@dataclass(frozen=True)
class Arg:
    """One named argument: kind "float", "int", "str" or "vector" (of floats)."""

    name: str
    kind: str
    doc: str
    default: Any = None  # _REQUIRED: must be given
    choices: tuple[str, ...] | None = None
    lo: float | None = None  # scalars: inclusive range; vectors: per element
    hi: float | None = None
    lengths: tuple[int, ...] = ()  # vectors: allowed lengths
    norm_max: float | None = None  # vectors: largest Euclidean norm


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _check(arg: Arg, value: Any) -> Any:
    n = arg.name
    if arg.kind == "str":
        if not isinstance(value, str):
            raise RequestError(f"{n} must be a string, got {value!r}")
        if arg.choices is not None and value not in arg.choices:
            raise RequestError(f"{n}={value!r} is not one of {', '.join(arg.choices)}")
        if not value.strip():
            raise RequestError(f"{n} must not be empty")
        return value
    if arg.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise RequestError(f"{n} must be an integer, got {value!r}")
        if (arg.lo is not None and value < arg.lo) or (arg.hi is not None and value > arg.hi):
            raise RequestError(f"{n}={value} is outside [{arg.lo:g}, {arg.hi:g}]")
        return int(value)
    if arg.kind == "float":
        if not _is_number(value):
            raise RequestError(f"{n} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise RequestError(f"{n} must be finite, got {value}")
        if (arg.lo is not None and value < arg.lo) or (arg.hi is not None and value > arg.hi):
            raise RequestError(f"{n}={value:g} is outside [{arg.lo:g}, {arg.hi:g}]")
        return value
    if arg.kind == "vector":
        if isinstance(value, str | bytes) or not hasattr(value, "__len__"):
            raise RequestError(f"{n} must be a list of numbers, got {value!r}")
        items = list(value)
        if not all(_is_number(v) for v in items):
            raise RequestError(f"{n} must be a list of numbers, got {items!r}")
        vec = [float(v) for v in items]
        if arg.lengths and len(vec) not in arg.lengths:
            want = " or ".join(str(k) for k in arg.lengths)
            raise RequestError(f"{n} must have {want} values, got {len(vec)}")
        if not all(math.isfinite(v) for v in vec):
            raise RequestError(f"{n} must be finite, got {vec}")
        for i, v in enumerate(vec):
            lo = arg.lo if arg.lo is not None else -math.inf
            hi = arg.hi if arg.hi is not None else math.inf
            if not lo <= v <= hi:
                raise RequestError(f"{n}[{i}]={v:g} is outside [{lo:g}, {hi:g}]")
        norm = math.sqrt(sum(v * v for v in vec))
        if arg.norm_max is not None and norm > arg.norm_max:
            raise RequestError(f"|{n}| = {norm:g} exceeds {arg.norm_max:g}")
        return vec
    raise AssertionError(f"bad Arg kind {arg.kind!r}")  # pragma: no cover


def parse_args(schema: Sequence[Arg], args: Mapping[str, Any]) -> dict[str, Any]:
    """Validate `args` against `schema`: unknown names, missing required ones, types, ranges.

    Returns every argument of the schema (defaults filled in, None = not given)."""
    by_name = {a.name: a for a in schema}
    unknown = sorted(set(args) - set(by_name))
    if unknown:
        raise RequestError(
            f"unknown argument(s) {', '.join(unknown)}; expected: {', '.join(by_name)}"
        )
    out: dict[str, Any] = {}
    for a in schema:
        if a.name in args and args[a.name] is not None:
            out[a.name] = _check(a, args[a.name])
        elif a.default is _REQUIRED:
            raise RequestError(f"missing argument {a.name} ({a.doc})")
        else:
            out[a.name] = a.default
    return out


def describe(schema: Sequence[Arg]) -> str:
    """One line per argument, for --help texts and error messages."""
    lines = []
    for a in schema:
        rng = ""
        if a.choices:
            rng = " (" + "|".join(a.choices) + ")"
        elif a.lo is not None or a.hi is not None:
            rng = f" [{a.lo:g}, {a.hi:g}]"
        req = " required" if a.default is _REQUIRED else ""
        lines.append(f"{a.name}: {a.kind}{rng}{req} - {a.doc}")
    return "\n".join(lines)


# --- /grasp/reset ----------------------------------------------------------------------------
RESET_ARGS: tuple[Arg, ...] = (
    Arg("object", "str", "object name (e.g. cube, 005_tomato_soup_can) or a mesh file path"),
    Arg(
        "x", "float", "object x in the world frame (m); with y, else sampled", None, None, *X_RANGE
    ),
    Arg(
        "y", "float", "object y in the world frame (m); with x, else sampled", None, None, *Y_RANGE
    ),
    Arg(
        "yaw",
        "float",
        "object yaw about world z (rad); else sampled",
        None,
        None,
        -4 * math.pi,
        4 * math.pi,
    ),
    Arg(
        "seed",
        "int",
        "seed of everything sampled in this episode; else the node's next",
        None,
        None,
        0,
        2**63 - 1,
    ),
    Arg("motion", "str", "object motion", STATIC, MOTIONS),
    Arg(
        "velocity",
        "vector",
        "initial (slide) or held (carried) planar velocity (m/s); else sampled",
        None,
        None,
        lengths=(2,),
        norm_max=MAX_OBJECT_SPEED,
    ),
    Arg("initial_state", "str", "episode start", NORMAL, INITIAL_STATES),
    Arg(
        "interaction_s",
        "float",
        "end the interaction this long after the start (sim s; the trial runner's "
        f"{contract.EPISODE_S:g}): the hand then holds, and a lockstep simulator advances no "
        "further until the lift test or the next reset; else it runs on",
        None,
        None,
        1.0 / contract.POLICY_RATE_HZ,
        3600.0,
    ),
    Arg(
        "push",
        "vector",
        "arm a push (m/s, world frame) with the episode, as /grasp/disturb kind=push with "
        "within does, but atomically: in lockstep no period runs before it is armed",
        None,
        None,
        lengths=(3,),
        norm_max=MAX_PUSH,
    ),
    Arg(
        "push_within",
        "float",
        "with push: it fires at the end of the first control period with the hand's key points "
        f"within this distance (m) of the object (default: the reactive task's "
        f"{REACTIVE_DISTANCE:g})",
        None,
        None,
        0.0,
        MAX_WITHIN,
    ),
)


@dataclass
class ResetRequest:
    object: str | None = None  # None: the node's current object
    x: float | None = None
    y: float | None = None
    yaw: float | None = None
    seed: int | None = None
    motion: str = STATIC
    velocity: list[float] | None = None
    initial_state: str = NORMAL
    interaction_s: float | None = None
    push: list[float] | None = None
    push_within: float | None = None

    def as_dict(self) -> dict:
        return asdict(self)

    def armed_push(self) -> DisturbRequest | None:
        """The push armed with the episode (None without one)."""
        if self.push is None:
            return None
        within = REACTIVE_DISTANCE if self.push_within is None else self.push_within
        return DisturbRequest("push", vector=list(self.push), frame="world", within=within)


def looks_like_path(name: str) -> bool:
    return os.sep in name or "/" in name or name.lower().endswith(MESH_SUFFIXES)


def parse_reset(args: Mapping[str, Any]) -> ResetRequest:
    a = parse_args(RESET_ARGS, args)
    req = ResetRequest(**a)
    if (req.x is None) != (req.y is None):
        raise RequestError("give both x and y, or neither (then the placement is sampled)")
    if req.object is not None and looks_like_path(req.object):
        if not req.object.lower().endswith(MESH_SUFFIXES):
            raise RequestError(
                f"object={req.object!r}: a mesh path must end in {', '.join(MESH_SUFFIXES)}"
            )
        if not os.path.isfile(req.object):
            raise RequestError(f"object={req.object!r}: no such mesh file")
    if req.initial_state != NORMAL:
        given = [k for k in ("x", "y", "yaw", "velocity") if getattr(req, k) is not None]
        if given:
            raise RequestError(
                f"initial_state={req.initial_state} places the hand and object itself; "
                f"drop {', '.join(given)}"
            )
        if req.motion != STATIC:
            raise RequestError(f"initial_state={req.initial_state} needs motion={STATIC}")
    if req.motion == STATIC and req.velocity is not None:
        raise RequestError(f"velocity needs motion={SLIDE} or motion={CARRIED}")
    if req.push_within is not None and req.push is None:
        raise RequestError("push_within needs push (the push it arms)")
    return req


def clear_of_hand(
    x: float, y: float, radius: float, footprint: tuple[float, float], min_distance: float
) -> str | None:
    """Why an object of footprint `radius` at (x, y) may not start there, or None if it may:
    it must not overlap the open hand's rectangle [0, fx] x [-fy, fy] in front of the palm
    (placement.HAND_FOOTPRINT) nor come closer than `min_distance` to the palm centre."""
    fx, fy = footprint
    if math.hypot(x, y) - radius < min_distance - 1e-9:
        return (
            f"x, y = {x:g}, {y:g}: the object (radius {radius:.3f} m) would start closer than "
            f"{min_distance:g} m to the palm"
        )
    dx = max(0.0, x - fx)
    dy = max(0.0, abs(y) - fy)
    if x > -radius and math.hypot(dx, dy) < radius + 0.005:
        return f"x, y = {x:g}, {y:g}: the object (radius {radius:.3f} m) would overlap the hand"
    return None


# --- /grasp/disturb --------------------------------------------------------------------------
DISTURB_ARGS: tuple[Arg, ...] = (
    Arg("kind", "str", "what to do to the object", _REQUIRED, DISTURB_KINDS),
    Arg(
        "vector",
        "vector",
        "push: velocity change (m/s); force: force (N); in `frame`",
        lengths=(3,),
    ),
    Arg(
        "duration",
        "float",
        "force: how long (s); push: spread over this long (0 = at once)",
        None,
        None,
        0.0,
        MAX_DURATION,
    ),
    Arg("position", "vector", "teleport: object body origin (m), world frame", lengths=(3,)),
    Arg(
        "quat",
        "vector",
        "teleport: orientation w, x, y, z (normalised); else unchanged",
        lengths=(4,),
    ),
    Arg(
        "frame",
        "str",
        "push, force: the vector's frame: world, or palm (x = the approach "
        "direction, z up; rotated by the wrist yaw when it is applied)",
        None,
        FRAMES,
    ),
    Arg(
        "within",
        "float",
        "push: arm it; it fires at the end of the first control period "
        "with the hand's key points within this distance (m) of the object (the reactive "
        "task's trigger), not now",
        None,
        None,
        0.0,
        MAX_WITHIN,
    ),
    Arg(
        "latest",
        "float",
        "push with within: fire at this episode time (s) at the latest",
        None,
        None,
        0.0,
        60.0,
    ),
)
_DISTURB_USES = {
    "push": ({"vector"}, {"duration", "frame", "within", "latest"}),  # (required, optional)
    "force": ({"vector", "duration"}, {"frame"}),
    "teleport": ({"position"}, {"quat"}),
}


@dataclass
class DisturbRequest:
    kind: str
    vector: list[float] | None = None
    duration: float | None = None
    position: list[float] | None = None
    quat: list[float] | None = None
    frame: str | None = None
    within: float | None = None
    latest: float | None = None

    def as_dict(self) -> dict:
        return {k: v for k, v in asdict(self).items() if v is not None}


def parse_disturb(args: Mapping[str, Any]) -> DisturbRequest:
    a = parse_args(DISTURB_ARGS, args)
    req = DisturbRequest(**a)
    required, optional = _DISTURB_USES[req.kind]
    given = {k for k, v in a.items() if k != "kind" and v is not None}
    missing = sorted(required - given)
    if missing:
        raise RequestError(f"kind={req.kind} needs {', '.join(missing)}")
    extra = sorted(given - required - optional)
    if extra:
        raise RequestError(f"{', '.join(extra)} is not an argument of kind={req.kind}")
    if req.vector is not None:
        norm = math.sqrt(sum(v * v for v in req.vector))
        limit, unit = (MAX_PUSH, "m/s") if req.kind == "push" else (MAX_FORCE, "N")
        if norm > limit:
            raise RequestError(f"|vector| = {norm:g} {unit} exceeds {limit:g} {unit}")
    if req.latest is not None and req.within is None:
        raise RequestError("latest needs within (it bounds when an armed push fires)")
    if req.kind == "force" and req.duration <= 0.0:
        raise RequestError(f"duration={req.duration:g} must be > 0 for kind=force")
    if req.position is not None:
        for i, (v, (lo, hi)) in enumerate(zip(req.position, TELEPORT_BOX, strict=True)):
            if not lo <= v <= hi:
                raise RequestError(f"position[{i}]={v:g} is outside [{lo:g}, {hi:g}]")
    if req.quat is not None:
        norm = math.sqrt(sum(v * v for v in req.quat))
        if norm < 1e-6:
            raise RequestError("quat must not be zero")
        req.quat = [v / norm for v in req.quat]
    return req


# --- /grasp/lift_test ------------------------------------------------------------------------
LIFT_ARGS: tuple[Arg, ...] = (
    Arg(
        "test",
        "str",
        f"lift, or lift then shake ({SHAKE_FORCE:g} N every {SHAKE_PERIOD:g} s)",
        "lift",
        LIFT_TESTS,
    ),
    Arg("seed", "int", "seed of the shake directions", 0, None, 0, 2**63 - 1),
)


@dataclass
class LiftRequest:
    test: str = "lift"
    seed: int = 0


def parse_lift(args: Mapping[str, Any]) -> LiftRequest:
    return LiftRequest(**parse_args(LIFT_ARGS, args))


# --- results ---------------------------------------------------------------------------------
def to_json(payload: Mapping[str, Any]) -> str:
    """Compact JSON; NaN/inf become null (strict JSON parsers reject them)."""

    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, Mapping):
            return {str(k): clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        if hasattr(v, "tolist"):  # numpy scalars and arrays
            return clean(v.tolist())
        return v

    return json.dumps(clean(dict(payload)), separators=(",", ":"), allow_nan=False)


# --- node helpers (pure Python): counters and throttled error logs ---------------------------
_DIGITS = re.compile(r"[-+]?\d[\d.e+-]*")


@dataclass
class DropLog:
    """Counts dropped inputs by reason and logs each kind of problem at most once per `period`
    seconds (steady clock), saying how many like it were suppressed in between.

    Messages are grouped by their text with the numbers blanked out, so a stream of one bad
    input logs once per period while a different problem still logs at once."""

    log: Callable[[str], None]
    period: float = 2.0
    counts: dict[str, int] = field(default_factory=dict)
    _last: dict[str, float] = field(default_factory=dict)
    _suppressed: dict[str, int] = field(default_factory=dict)

    def drop(self, counter: str, message: str) -> None:
        self.counts[counter] = self.counts.get(counter, 0) + 1
        key = counter + "|" + _DIGITS.sub("#", message)[:120]
        now = time.monotonic()
        last = self._last.get(key)
        if last is not None and now - last < self.period:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return
        n = self._suppressed.pop(key, 0)
        self._last[key] = now
        self.log(message + (f" ({n} similar suppressed)" if n else ""))

    def total(self) -> int:
        return sum(self.counts.values())


# --- message helpers (import rcl_interfaces / rclpy when called) -----------------------------
def args_from_parameters(parameters: Sequence[Any]) -> dict[str, Any]:
    """{name: Python value} from the request's rcl_interfaces/msg/Parameter list (arrays become
    lists); a duplicate name or an unset value is a RequestError."""
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import parameter_value_to_python

    out: dict[str, Any] = {}
    for p in parameters:
        if p.name in out:
            raise RequestError(f"argument {p.name} given twice")
        if p.value.type == ParameterType.PARAMETER_NOT_SET:
            raise RequestError(f"argument {p.name} has no value (type NOT_SET)")
        v = parameter_value_to_python(p.value)
        out[p.name] = list(v) if not isinstance(v, str | bytes | int | float | bool) else v
    return out


def parameters_from_args(args: Mapping[str, Any]) -> list[Any]:
    """rcl_interfaces/msg/Parameter list from {name: value}; None values are left out, lists
    with any float become double arrays."""
    from rclpy.parameter import Parameter

    out = []
    for name, v in args.items():
        if v is None:
            continue
        if isinstance(v, list | tuple):
            v = [float(x) for x in v] if any(isinstance(x, float) for x in v) else list(v)
        elif hasattr(v, "item"):  # numpy scalar
            v = v.item()
        out.append(Parameter(name, value=v).to_parameter_msg())
    return out


def make_request(args: Mapping[str, Any]) -> Any:
    from rcl_interfaces.srv import SetParameters

    return SetParameters.Request(parameters=parameters_from_args(args))


def fill_response(response: Any, ok: bool, payload: Mapping[str, Any] | str) -> Any:
    """Put one SetParametersResult into `response`: JSON of payload when ok, else the reason."""
    from rcl_interfaces.msg import SetParametersResult

    reason = to_json(payload) if ok and not isinstance(payload, str) else str(payload)
    response.results = [SetParametersResult(successful=bool(ok), reason=reason)]
    return response


def read_response(response: Any) -> tuple[bool, dict[str, Any] | str]:
    """(successful, the result as a dict) or (False, the reason text)."""
    if len(response.results) != 1:
        return False, f"expected one result, got {len(response.results)}"
    r = response.results[0]
    if not r.successful:
        return False, r.reason
    try:
        return True, json.loads(r.reason) if r.reason else {}
    except json.JSONDecodeError:
        return True, {"message": r.reason}
