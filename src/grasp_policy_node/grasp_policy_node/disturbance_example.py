"""inject_disturbance: push, pull or move the object through the /grasp/disturb service.

    inject_disturbance push 0 1.25 0                  # velocity change (m/s), world frame
    inject_disturbance push 0 1.25 0 --duration 0.2   # the same change spread over 0.2 s
    inject_disturbance force 0 0 5 --duration 0.5     # 5 N upwards for 0.5 s
    inject_disturbance teleport 0.3 0 0 --quat 1 0 0 0
    inject_disturbance push 0 1.25 0 --frame palm --within 0.02   # armed: the reactive task's push

A short example of calling one of the stack's services from your own code. The service type is
the standard rcl_interfaces/srv/SetParameters used as a typed argument list (why: see
grasp_msgs_py.services): each request parameter is one named argument, and the response holds
one result whose `successful` says whether it was done and whose `reason` is the JSON result
(or, on failure, why nothing was done). Exit code: 0 done, 1 refused, 2 no service.
"""

from __future__ import annotations

import argparse
import sys

import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

from grasp_msgs_py import contract, services


def build_request(
    kind: str,
    values: list[float],
    duration: float | None = None,
    quat: list[float] | None = None,
    frame: str | None = None,
    within: float | None = None,
    latest: float | None = None,
) -> SetParameters.Request:
    """The request, written out parameter by parameter to show the message itself
    (grasp_msgs_py.services.make_request(dict) does the same in one line)."""

    def string(name: str, v: str) -> Parameter:
        return Parameter(
            name=name, value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)
        )

    def double(name: str, v: float) -> Parameter:
        return Parameter(
            name=name,
            value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(v)),
        )

    def doubles(name: str, v: list[float]) -> Parameter:
        return Parameter(
            name=name,
            value=ParameterValue(
                type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[float(x) for x in v]
            ),
        )

    params = [string("kind", kind)]
    # push and force take a 3-vector; teleport takes a position (and optionally a quaternion)
    params.append(doubles("position" if kind == "teleport" else "vector", values))
    if duration is not None:
        params.append(double("duration", duration))
    if quat is not None:
        params.append(doubles("quat", quat))
    if frame is not None:
        params.append(string("frame", frame))
    for name, v in (("within", within), ("latest", latest)):
        if v is not None:
            params.append(double(name, v))
    return SetParameters.Request(parameters=params)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="inject_disturbance", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "kind",
        choices=services.DISTURB_KINDS,
        help="push: x y z is a velocity change (m/s); force: a force (N) for --duration; "
        "teleport: the object's position (m, world frame)",
    )
    ap.add_argument("x", type=float, help="m/s (push), N (force) or m (teleport)")
    ap.add_argument("y", type=float, help="m/s (push), N (force) or m (teleport)")
    ap.add_argument("z", type=float, help="m/s (push), N (force) or m (teleport)")
    ap.add_argument(
        "--duration",
        type=float,
        default=None,
        help="s: how long a force acts (force: required); push: spread over this long",
    )
    ap.add_argument(
        "--quat",
        type=float,
        nargs=4,
        default=None,
        metavar=("W", "X", "Y", "Z"),
        help="teleport: orientation quaternion (normalised), world frame",
    )
    ap.add_argument(
        "--frame",
        choices=services.FRAMES,
        default=None,
        help="the vector's frame (default world; palm: x = the approach direction)",
    )
    ap.add_argument(
        "--within",
        type=float,
        default=None,
        help="m: arm the push; the simulator fires it once the hand is this close",
    )
    ap.add_argument(
        "--latest",
        type=float,
        default=None,
        help="s of episode time: an armed push fires then at the latest",
    )
    ap.add_argument("--timeout", type=float, default=10.0, help="s to wait for the service")
    args, ros_args = ap.parse_known_args(argv)

    rclpy.init(args=ros_args)  # the usual --ros-args (remapping, ...) still work
    node = rclpy.create_node("inject_disturbance")
    try:
        # 1. a client of the service, and wait until the simulator offers it
        client = node.create_client(SetParameters, contract.SRV_DISTURB)
        if not client.wait_for_service(timeout_sec=args.timeout):
            print(
                f"{contract.SRV_DISTURB} is not available (is sim_node running, on the same "
                "ROS_DOMAIN_ID?)",
                file=sys.stderr,
            )
            return 2
        # 2. the request: named, typed arguments
        request = build_request(
            args.kind,
            [args.x, args.y, args.z],
            args.duration,
            args.quat,
            args.frame,
            args.within,
            args.latest,
        )
        # 3. call it and wait for the answer (spinning this node meanwhile)
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=args.timeout)
        if not future.done():
            print(
                f"{contract.SRV_DISTURB} did not answer within {args.timeout:g} s", file=sys.stderr
            )
            return 2
        # 4. one result: successful + reason (the JSON result, or why it was refused)
        ok, result = services.read_response(future.result())
        if not ok:
            print(f"refused: {result}", file=sys.stderr)
            return 1
        print(services.to_json(result))
        return 0
    except KeyboardInterrupt:
        return 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
