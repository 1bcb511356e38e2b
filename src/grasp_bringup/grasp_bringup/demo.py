"""The demo scenario: reset a moving object, grasp it, push it away mid-way through
/grasp/disturb, re-grasp, then the lift (or shake) test; and its printed summary."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from grasp_bringup.processes import StackError
from grasp_bringup.stack_client import StackClient, describe_disturbance, describe_start
from grasp_msgs_py import contract, services


@dataclass
class DemoOptions:
    """The demo's episode; the defaults are the trial runner's reactive task (its push once the
    hand is close, fired by the simulator) on a carried cube, a seed that the scripted baseline
    and the shipped policy both recover from (not every seed is)."""

    object: str = "cube"
    motion: str = services.CARRIED
    seed: int = 2
    push_speed: float = services.REACTIVE_SPEED  # m/s
    push_angle: float = 90.0  # deg in the palm frame: 0 = along the approach, 90 = to finger 3
    push_distance: float = services.REACTIVE_DISTANCE  # m: push once the hand is this close
    push_after: float = 4.0  # s of sim time: push then at the latest
    episode_s: float = contract.EPISODE_S  # the interaction's length (as in training)
    settle_s: float = 0.5  # after a secured re-grasp, hold this long before lifting
    test: str = "lift"
    x: float | None = None
    y: float | None = None


def run_demo(
    client: StackClient,
    opt: DemoOptions,
    say: Callable[[str], None],
    alive: Callable[[], None] | None = None,
) -> dict:
    """Reset, grasp, push mid-way, re-grasp, lift; returns a summary dict (see `success`)."""
    wall0 = time.monotonic()
    args: dict[str, Any] = {"object": opt.object, "motion": opt.motion, "seed": opt.seed}
    if opt.x is not None:
        args.update(x=opt.x, y=opt.y)
    info = client.reset(**args)
    say(describe_start(info))
    ep = info["episode"]

    def this_episode(c: dict) -> bool:
        return c.get("episode") == ep

    # armed in the simulator, which fires it at the end of the first control period with the
    # hand within push_distance (the trial runner's reactive trigger), whatever this client's
    # timing; horizontal, at push_angle in the palm frame (x = the approach direction)
    ang = math.radians(opt.push_angle)
    client.disturb(
        kind="push",
        vector=[opt.push_speed * math.cos(ang), opt.push_speed * math.sin(ang), 0.0],
        frame="palm",
        within=opt.push_distance,
        latest=opt.push_after,
    )
    c = client.wait_for(
        lambda c: this_episode(c) and (c.get("disturbance") is not None or c.get("finished")),
        120.0,
        alive,
    )
    if c is None:
        raise StackError("the episode does not advance (no /grasp/contact_state)")
    out = c.get("disturbance")
    if out is None:
        raise StackError("the episode finished before the armed push fired")
    say(
        f"t = {out['t']:.2f} s: {describe_disturbance(out)} (hand-object distance "
        f"{out['distance'] * 100:.1f} cm)"
    )
    pushed_t = out["t"]
    secured = client.wait_for(
        lambda c: (
            this_episode(c)
            and (
                (
                    c.get("secured")
                    and c.get("secured_at") is not None
                    and c["secured_at"] >= pushed_t
                    and c["t"] >= c["secured_at"] + opt.settle_s
                )
                or c["t"] >= opt.episode_s
            )
        ),
        120.0,
        alive,
    )
    if secured is None:
        raise StackError("the episode does not advance (no /grasp/contact_state)")
    if secured.get("secured"):
        say(
            f"t = {secured['t']:.2f} s: re-grasp secured {secured['secured_at'] - pushed_t:.2f} s "
            "after the push: lift test"
        )
    elif secured.get("secured_at") is not None and secured["secured_at"] >= pushed_t:
        sa = secured["secured_at"]
        say(
            f"t = {secured['t']:.2f} s: re-grasp secured at {sa:.2f} s ({sa - pushed_t:.2f} s "
            f"after the push) but not held still for {opt.settle_s:g} s since: lift test at the "
            "interaction's end"
        )
    else:
        say(
            f"t = {secured['t']:.2f} s: no secured grasp after the push within "
            f"{opt.episode_s:g} s: lift test anyway"
        )
    res = client.lift_test(test=opt.test, seed=opt.seed)
    wall = time.monotonic() - wall0
    return {
        "info": info,
        "push": out,
        "lift": res,
        "wall_s": wall,
        "sim_s": res["interaction_s"] + services.LIFT_TEST_S,
        "success": bool(res["success"]),
        "timeline": [(e.t, e.what) for e in client.timeline()],
    }


def print_summary(summary: dict, say: Callable[[str], None]) -> None:
    lift = summary["lift"]
    say("timeline (sim time since the reset):")
    for t, what in summary["timeline"]:
        say(f"  {t:6.2f} s  {what}")
    rec = lift.get("recovery_time")
    say(
        f"{lift['test']} test: {'SUCCESS' if lift['success'] else 'FAILED'} ({lift['reason']}): "
        f"held {lift['time_held']:.2f} s, clearance {lift['clearance'] * 100:.1f} cm"
        + (f", recovered {rec:.2f} s after the push" if rec is not None else "")
    )
    lift_wall = float(lift.get("wall_s") or 0.0)
    inter_wall = max(summary["wall_s"] - lift_wall, 1e-9)
    rtf = lift["interaction_s"] / inter_wall
    say(
        f"took {summary['wall_s']:.1f} s wall: {lift['interaction_s']:.2f} s of interaction "
        f"(sim time) in {inter_wall:.1f} s (real-time factor {rtf:.1f}), then the "
        f"{lift['test']} test's {services.LIFT_TEST_S:g} s in {lift_wall:.1f} s"
    )
