"""Trials through the three-node stack: the trial runner's trials (same starts, pushes, seeds and
interaction length) run by sim_node, perception_node and policy_node in lockstep, so the figures
the nodes give stand beside the offline ones (Table I's stack rows).

Each trial: /grasp/reset at the trial's start (its pose from `trial.trial_start`) with the
interaction ending after the offline episode's length and, for the reactive task, the push
armed with it at the trial runner's trigger distance (so no lockstep period runs before it is
armed), then /grasp/lift_test. What differs from offline: the clouds travel as float32
(observations up to 1e-5 apart, tests/test_nodes_parity.py), which a policy in contact can
amplify, one simulation per trial, and a self-collision or ground contact does not end the
interaction early. Not yet reproducible run to run: the same trial repeated in one stack mostly
gives the same record, but now and then (about 1 in 3 first trials after another task or a
start-up) its approach runs a control period late or its clearance differs by micrometres;
not traced (the push race and a first frame overtaking its episode's info are ruled out).
The nodes' own answers (secured grasp, recovery time, reopening contacts) come from the same
tracker as the trial runner's (`grasp_sim_node.episode`).
"""

from __future__ import annotations

import time
from collections.abc import Callable

from grasp_learning import trial
from grasp_learning.config import EnvConfig, default_config
from grasp_msgs_py import services
from grasp_sim_node.object_spec import ObjectSpec

TASKS = (services.STATIC, trial.REACTIVE)  # normal starts: their pose travels in the reset
RESULT_FIELDS = (
    "success",
    "reason",
    "time_held",
    "clearance",
    "secured_at",
    "failure_at",
    "recovery_time",
    "outer_contact",
    "reopen_outer_contact",
    "interaction_s",
    "first_contact_at",
)


def run_stack_trial(
    client,
    obj: str,
    spec: ObjectSpec,
    task: str,
    index: int,
    config: EnvConfig | None = None,
    test: str = "lift",
    alive: Callable[[], None] | None = None,
    timeout: float = 300.0,
) -> dict:
    """Run trial `index` of `task` on object `obj` (a name the simulator knows, or a mesh path;
    `spec` its loaded spec) through the stack behind `client` (a grasp_bringup StackClient);
    returns its record, with the trial runner's fields."""
    if task not in TASKS:
        raise ValueError(f"the stack runs the {' and '.join(TASKS)} tasks, not {task!r}")
    cfg = config or default_config()
    start, push = trial.trial_start(spec, task, index, cfg)
    seed = trial.trial_seed(spec.name, task, index)
    t0 = time.monotonic()
    info = client.reset(
        object=obj,
        motion=services.STATIC,
        x=float(start.obj_xy[0]),
        y=float(start.obj_xy[1]),
        yaw=float(start.obj_yaw),
        seed=seed,
        interaction_s=cfg.episode_seconds,
        # armed with the reset, so no lockstep period runs before it (a push armed by a later
        # /grasp/disturb raced the uncapped simulation: it could fire late, once the hand
        # was already within the distance)
        **(
            {}
            if push is None
            else {"push": [float(v) for v in push], "push_within": services.REACTIVE_DISTANCE}
        ),
    )
    end = cfg.max_steps * cfg.control_dt - 1e-9
    done = client.wait_for(
        lambda c: c.get("episode") == info["episode"] and c["t"] >= end, timeout, alive
    )
    if done is None:
        raise TimeoutError(
            f"{obj} {task} trial {index}: the stack did not reach t = {end:.2f} s within "
            f"{timeout:g} s"
        )
    lift = client.lift_test(test, seed=seed)
    return {
        "obj": spec.name,
        "task": task,
        "index": index,
        "seed": seed,
        "noise": False,
        "test": test,
        **{k: lift.get(k) for k in RESULT_FIELDS},
        "ended_early": None,
        "self_collision": lift.get("self_collision"),
        "ground": lift.get("ground"),
        "disturbances": lift.get("disturbances"),
        "wall_s": round(time.monotonic() - t0, 3),
    }
