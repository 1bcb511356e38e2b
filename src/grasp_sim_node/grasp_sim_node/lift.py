"""The lift and shake tests (paper section IV-A), written once and used by every evaluation.

The lift starts when the interaction ends, whatever the state: the hand rises 0.15 m at
0.1 m/s with fixed orientation, finger targets frozen at their last values, then holds.
Success: 10 s after the lift starts the object's lowest point is at least 5 cm above the ground
and it touched at least two hand links throughout the hold. Shake: the same with a 12 N force
at the object's centre of mass whose direction is redrawn uniformly on the sphere every 0.3 s
once the hand is at the top, until the grip is lost (a dropped object lies where it fell, so its
clearance is the drop's, not a flight under the force).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from grasp_msgs_py.services import LIFT_TEST_S, SHAKE_FORCE, SHAKE_PERIOD
from grasp_sim_node.sim import GraspSim

LIFT_HEIGHT = 0.15  # m, the wrist's rise (the training lift phase's too)
LIFT_SPEED = 0.1  # m/s, its rate
DURATION = LIFT_TEST_S  # s from the start of the lift
MIN_CLEARANCE = 0.05  # m, object's lowest point above the ground at the end
MIN_LINKS = 2
CHECK_SUBSTEPS = 10  # contacts are checked every 20 ms (a divisor of the shake period)


@dataclass
class LiftResult:
    success: bool
    reason: str  # "ok", "dropped" (fewer than two links during the hold), "too_low", "unstable"
    time_held: float  # s from the start of the lift to the first loss of grip (DURATION if none)
    clearance: float  # m, the object's lowest point above the ground at the end
    shake: bool
    shake_forces: list[list[float]] = field(default_factory=list)  # each drawn force (N)
    shake_times: list[float] = field(default_factory=list)  # when each was drawn (s after start)

    def as_dict(self) -> dict:
        return {
            "success": self.success,
            "reason": self.reason,
            "time_held": self.time_held,
            "clearance": self.clearance,
            "shake": self.shake,
        }


def random_unit(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def lift_test(
    sim: GraspSim, shake: bool = False, rng: np.random.Generator | None = None
) -> list[LiftResult]:
    """Run the lift (or shake) test in every environment of `sim` at once."""
    rng = rng if rng is not None else np.random.default_rng(0)
    n = sim.n_envs
    sub = CHECK_SUBSTEPS
    dt = sim.dt * sub
    rise_chunks = int(round(LIFT_HEIGHT / LIFT_SPEED / dt))
    total = int(round(DURATION / dt))
    period = int(round(SHAKE_PERIOD / dt))
    d = sim.dist
    d.drive_on[:] = False
    d.force[:] = 0.0
    d.remaining[:] = 0
    d.shake[:] = 0.0
    held = np.ones(n, bool)
    t_lost = np.full(n, DURATION)
    forces: list[list[list[float]]] = [[] for _ in range(n)]
    times: list[float] = []
    wrist = np.zeros((n, 4))
    for k in range(total):
        wrist[:, 2] = LIFT_SPEED if k < rise_chunks else 0.0
        sim.ctrl[:, sim.act_wrist] = wrist
        if shake and k >= rise_chunks and (k - rise_chunks) % period == 0:
            f = SHAKE_FORCE * random_unit(rng, n)
            d.shake[:] = f * held[:, None]
            times.append(k * dt)
            for e in range(n):
                forces[e].append(f[e].tolist())
        sim.step(sub)
        if k >= rise_chunks:
            lost = held & (sim.contacts().links < MIN_LINKS)
            t_lost[lost] = (k + 1) * dt
            held &= ~lost
            d.shake[lost] = 0.0
    d.shake[:] = 0.0
    results = []
    finite = np.isfinite(sim.qpos).all(1)
    for e in range(n):
        clearance = float(sim.object_vertices_world(e)[:, 2].min()) if finite[e] else float("nan")
        if not finite[e]:
            reason = "unstable"
        elif not held[e]:
            reason = "dropped"
        elif clearance < MIN_CLEARANCE:
            reason = "too_low"
        else:
            reason = "ok"
        results.append(
            LiftResult(
                reason == "ok", reason, float(t_lost[e]), clearance, shake, forces[e], list(times)
            )
        )
    return results
