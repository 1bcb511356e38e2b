"""grasp_msgs_py.services: the argument lists of /grasp/reset, /grasp/disturb, /grasp/lift_test."""

from __future__ import annotations

import json
import math

import pytest

from grasp_msgs_py import contract, services
from grasp_msgs_py.services import RequestError


# --- reset -----------------------------------------------------------------------------------
def test_reset_defaults_and_full_request() -> None:
    r = services.parse_reset({})
    assert (r.object, r.x, r.y, r.seed, r.motion, r.initial_state) == (
        None,
        None,
        None,
        None,
        "static",
        "normal",
    )
    r = services.parse_reset(
        {
            "object": "cube",
            "x": 0.3,
            "y": -0.05,
            "yaw": 0.2,
            "seed": 7,
            "motion": "slide",
            "velocity": [0.1, 0],
            "initial_state": "normal",
        }
    )
    assert (r.object, r.x, r.y, r.yaw, r.seed) == ("cube", 0.3, -0.05, 0.2, 7)
    assert r.velocity == [0.1, 0.0] and all(isinstance(v, float) for v in r.velocity)
    assert r.armed_push() is None
    armed = services.parse_reset({"push": [0.0, 1.25, 0.0]}).armed_push()
    assert (armed.kind, armed.vector, armed.frame) == ("push", [0.0, 1.25, 0.0], "world")
    assert armed.within == services.REACTIVE_DISTANCE
    armed = services.parse_reset({"push": [1, 0, 0], "push_within": 0.05}).armed_push()
    assert armed.within == 0.05


def test_reset_ints_are_accepted_as_floats() -> None:
    r = services.parse_reset({"x": 0, "y": 0})  # an IntegerValue from a hand-typed request
    assert isinstance(r.x, float) and r.x == 0.0


@pytest.mark.parametrize(
    ("args", "words"),
    [
        ({"x": 5.0, "y": 0.0}, ["x=5", "outside"]),
        ({"x": 0.3}, ["both x and y"]),
        ({"y": math.nan, "x": 0.3}, ["y must be finite"]),
        ({"motion": "fly"}, ["motion='fly'", "static, slide, carried"]),
        ({"initial_state": "upside_down"}, ["initial_state"]),
        ({"seed": -1}, ["seed=-1"]),
        ({"seed": 1.5}, ["seed must be an integer"]),
        ({"seed": True}, ["seed must be an integer"]),
        ({"x": "0.3", "y": 0.0}, ["x must be a number"]),
        ({"velocity": [0.1, 0.0]}, ["velocity needs motion=slide or motion=carried"]),
        ({"motion": "slide", "velocity": [2.0, 0.0]}, ["|velocity|", "exceeds 1"]),
        ({"motion": "slide", "velocity": [0.1, 0.0, 0.0]}, ["velocity must have 2 values"]),
        ({"initial_state": "close_fingers", "x": 0.3, "y": 0.0}, ["drop x, y"]),
        ({"initial_state": "shallow_grasp", "motion": "slide"}, ["needs motion=static"]),
        ({"colour": "red"}, ["unknown argument(s) colour", "expected: object, x"]),
        ({"object": ""}, ["object must not be empty"]),
        ({"object": "/no/such/mesh.stl"}, ["no such mesh file"]),
        ({"object": "/etc/hostname"}, ["must end in .stl, .obj"]),
        ({"push_within": 0.02}, ["push_within needs push"]),
        ({"push": [6.0, 0.0, 0.0]}, ["|push|", "exceeds 5"]),
        ({"push": [1.0, 0.0]}, ["push must have 3 values"]),
    ],
)
def test_reset_refusals_name_the_argument(args: dict, words: list[str]) -> None:
    with pytest.raises(RequestError) as e:
        services.parse_reset(args)
    for w in words:
        assert w in str(e.value), str(e.value)


def test_reset_mesh_path_must_exist(tmp_path) -> None:
    mesh = tmp_path / "thing.stl"
    mesh.write_text("solid x\nendsolid x\n")
    assert services.parse_reset({"object": str(mesh)}).object == str(mesh)


def test_clear_of_hand() -> None:
    fp, dmin = (0.137, 0.068), 0.12
    assert services.clear_of_hand(0.3, 0.0, 0.04, fp, dmin) is None
    assert "overlap the hand" in services.clear_of_hand(0.17, 0.0, 0.04, fp, dmin)
    assert "closer than" in services.clear_of_hand(0.05, 0.0, 0.01, fp, dmin)
    assert services.clear_of_hand(-0.05, 0.3, 0.04, fp, dmin) is None  # beside the palm


# --- disturb ---------------------------------------------------------------------------------
def test_disturb_kinds() -> None:
    r = services.parse_disturb({"kind": "push", "vector": [0.0, 1.25, 0.0], "duration": 0.2})
    assert (r.kind, r.vector, r.duration) == ("push", [0.0, 1.25, 0.0], 0.2)
    assert services.parse_disturb({"kind": "push", "vector": [1, 0, 0]}).duration is None
    r = services.parse_disturb({"kind": "force", "vector": [0, 0, 5.0], "duration": 0.5})
    assert r.as_dict() == {"kind": "force", "vector": [0.0, 0.0, 5.0], "duration": 0.5}
    r = services.parse_disturb({"kind": "teleport", "position": [0.3, 0, 0], "quat": [2, 0, 0, 0]})
    assert r.quat == [1.0, 0.0, 0.0, 0.0]  # normalised
    assert services.parse_disturb({"kind": "teleport", "position": [0.3, 0, 0]}).quat is None
    r = services.parse_disturb(
        {"kind": "push", "vector": [0, 1.25, 0], "frame": "palm", "within": 0.02, "latest": 4}
    )
    assert (r.frame, r.within, r.latest) == ("palm", 0.02, 4.0)
    assert r.as_dict() == {
        "kind": "push",
        "vector": [0.0, 1.25, 0.0],
        "frame": "palm",
        "within": 0.02,
        "latest": 4.0,
    }
    r = services.parse_disturb(
        {"kind": "force", "vector": [1, 0, 0], "duration": 1, "frame": "palm"}
    )
    assert r.frame == "palm" and r.within is None


@pytest.mark.parametrize(
    ("args", "words"),
    [
        ({}, ["missing argument kind"]),
        ({"kind": "explode"}, ["kind='explode'", "push, force, teleport"]),
        ({"kind": "push"}, ["kind=push needs vector"]),
        ({"kind": "push", "vector": [0, 9.0, 0]}, ["|vector| = 9 m/s exceeds 5 m/s"]),
        ({"kind": "push", "vector": [0, 1.0]}, ["vector must have 3 values"]),
        ({"kind": "push", "vector": [0, math.inf, 0]}, ["vector must be finite"]),
        ({"kind": "push", "vector": ["a", 0, 0]}, ["vector must be a list of numbers"]),
        (
            {"kind": "push", "vector": [0, 1, 0], "position": [0, 0, 0]},
            ["position is not an argument of kind=push"],
        ),
        ({"kind": "force", "vector": [0, 0, 5]}, ["kind=force needs duration"]),
        ({"kind": "force", "vector": [0, 0, 5], "duration": 0.0}, ["duration=0 must be > 0"]),
        ({"kind": "force", "vector": [0, 0, 500], "duration": 1.0}, ["exceeds 100 N"]),
        ({"kind": "force", "vector": [0, 0, 5], "duration": 60.0}, ["duration=60 is outside"]),
        ({"kind": "teleport", "position": [0.3, 0, -1]}, ["position[2]=-1 is outside"]),
        ({"kind": "teleport", "position": [0.3, 0, 0], "quat": [0, 0, 0, 0]}, ["quat must not"]),
        ({"kind": "teleport", "vector": [0, 0, 0]}, ["kind=teleport needs position"]),
        ({"kind": "push", "vector": [0, 1, 0], "frame": "hand"}, ["frame='hand'", "world, palm"]),
        ({"kind": "push", "vector": [0, 1, 0], "within": -0.1}, ["within=-0.1 is outside"]),
        ({"kind": "push", "vector": [0, 1, 0], "latest": 2.0}, ["latest needs within"]),
        (
            {"kind": "force", "vector": [0, 0, 5], "duration": 1.0, "within": 0.02},
            ["within is not an argument of kind=force"],
        ),
        (
            {"kind": "teleport", "position": [0.3, 0, 0], "frame": "palm"},
            ["frame is not an argument of kind=teleport"],
        ),
    ],
)
def test_disturb_refusals(args: dict, words: list[str]) -> None:
    with pytest.raises(RequestError) as e:
        services.parse_disturb(args)
    for w in words:
        assert w in str(e.value), str(e.value)


# --- lift test -------------------------------------------------------------------------------
def test_lift_args() -> None:
    assert services.parse_lift({}) == services.LiftRequest("lift", 0)
    assert services.parse_lift({"test": "shake", "seed": 3}) == services.LiftRequest("shake", 3)
    with pytest.raises(RequestError, match="test='wobble'"):
        services.parse_lift({"test": "wobble"})
    with pytest.raises(RequestError, match="unknown argument"):
        services.parse_lift({"height": 0.2})


# --- results, messages and the throttled drop log --------------------------------------------
def test_to_json_is_strict() -> None:
    import numpy as np

    doc = json.loads(
        services.to_json(
            {"a": math.nan, "b": np.float32(1.5), "c": np.arange(2), "d": (math.inf, 1)}
        )
    )
    assert doc == {"a": None, "b": 1.5, "c": [0, 1], "d": [None, 1]}


def test_request_round_trip_through_messages() -> None:
    args = {
        "kind": "push",
        "vector": [0, 1.25, 0],
        "duration": 0.2,
        "seed": 3,
        "name": "x",
        "flag": True,
        "skip": None,
    }
    req = services.make_request(args)
    assert [p.name for p in req.parameters] == [
        "kind",
        "vector",
        "duration",
        "seed",
        "name",
        "flag",
    ]
    back = services.args_from_parameters(req.parameters)
    assert back == {
        "kind": "push",
        "vector": [0.0, 1.25, 0.0],
        "duration": 0.2,
        "seed": 3,
        "name": "x",
        "flag": True,
    }
    assert services.parse_disturb({k: back[k] for k in ("kind", "vector", "duration")}).vector == [
        0.0,
        1.25,
        0.0,
    ]


def test_args_from_parameters_refuses_duplicates_and_unset() -> None:
    from rcl_interfaces.msg import Parameter, ParameterValue

    p = services.parameters_from_args({"kind": "push"})[0]
    with pytest.raises(RequestError, match="given twice"):
        services.args_from_parameters([p, p])
    with pytest.raises(RequestError, match="NOT_SET"):
        services.args_from_parameters([Parameter(name="kind", value=ParameterValue())])


def test_response_helpers() -> None:
    from rcl_interfaces.srv import SetParameters

    r = services.fill_response(SetParameters.Response(), True, {"episode": 2, "t": math.nan})
    assert services.read_response(r) == (True, {"episode": 2, "t": None})
    r = services.fill_response(SetParameters.Response(), False, "x=5 is outside [-0.1, 0.8]")
    assert services.read_response(r) == (False, "x=5 is outside [-0.1, 0.8]")
    assert services.read_response(SetParameters.Response())[0] is False


def test_service_types_cover_the_contract() -> None:
    assert set(services.SERVICE_TYPES) == {
        contract.SRV_RESET,
        contract.SRV_DISTURB,
        contract.SRV_LIFT_TEST,
        contract.SRV_STEP,
    }


def test_drop_log_counts_all_and_throttles_by_kind() -> None:
    lines: list[str] = []
    log = services.DropLog(lines.append, period=60.0)
    log.drop("bad_cloud", "cloud lacks field(s) ['z']")
    log.drop("bad_cloud", "cloud has 10 bytes, expected 16")
    for i in range(5):
        log.drop("bad_cloud", f"cloud has {i} bytes, expected 16")  # same kind: suppressed
    assert log.counts == {"bad_cloud": 7} and log.total() == 7
    assert lines == ["cloud lacks field(s) ['z']", "cloud has 10 bytes, expected 16"]
    log.period = 0.0
    log.drop("bad_cloud", "cloud has 99 bytes, expected 16")
    assert lines[-1] == "cloud has 99 bytes, expected 16 (5 similar suppressed)"
