"""Where one 500 Hz physics substep's time goes, per training object, reaching vs grasping.

The scripted baseline drives one simulation per training object; at two moments (a reaching
step and a grasping step) each simulation's state is copied into a single `MjData` of that
simulation's model (its object's), and `mj_step` runs `--substeps` times from it with
MuJoCo's own stage timers (the fastest of `--repeats` interleaved runs). Printed per stage:
microseconds per substep, with the contact count and constraint rows. "sensors off" skips the
contact counters, which feed nothing back into the dynamics: `GraspSim.step` computes them
only on each call's last substep, so 19 of a control step's 20 substeps cost that. The other
variants (measurement only; each changes the simulation, which is why the project does not
use them): multi-contact
collision off (one contact per geom pair), round objects at condim 4 (no rolling friction) and
MuJoCo's sleeping of resting bodies (a resting object before the hand arrives).

    python benchmarks/physics_profile.py [--reach-step 30] [--grasp-step 120] [--substeps 1000]
                                         [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import time

import mujoco

from grasp_learning.env import GraspVecEnv
from grasp_policy_node.scripted import ScriptedPolicy

STAGES = {
    "kinematics": "mjTIMER_POS_KINEMATICS",
    "inertia": "mjTIMER_POS_INERTIA",
    "collision": "mjTIMER_POS_COLLISION",
    "make rows": "mjTIMER_POS_MAKE",
    "solver": "mjTIMER_CONSTRAINT",
    "velocity": "mjTIMER_VELOCITY",
    "actuation": "mjTIMER_ACTUATION",
    "advance": "mjTIMER_ADVANCE",
}
VARIANTS = ("default", "sensors off", "multiccd off", "round condim 4", "sleep on")


def model_for(env: GraspVecEnv, e: int, variant: str) -> mujoco.MjModel:
    """A copy of simulation e's model (`Batch.get_model`), with the variant."""
    m = env.sim.batch.get_model(e)
    if variant == "sensors off":
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    elif variant == "multiccd off":
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_MULTICCD
    elif variant == "round condim 4":
        m.geom_condim[m.geom_condim == 6] = 4
    elif variant == "sleep on":
        m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
    return m


def profile(m: mujoco.MjModel, src: mujoco.MjData | dict, substeps: int) -> dict:
    d = mujoco.MjData(m)
    names = ("qpos", "qvel", "act", "ctrl", "xfrc_applied")
    if isinstance(src, dict):
        for name in names:
            getattr(d, name)[:] = src[name]
    else:
        for name in (*names, "qacc_warmstart"):
            getattr(d, name)[:] = getattr(src, name)
        d.time = src.time
    mujoco.mj_forward(m, d)
    ncon = nefc = 0
    t0 = time.perf_counter()
    for _ in range(substeps):
        mujoco.mj_step(m, d)
        ncon += d.ncon
        nefc += d.nefc
    wall = (time.perf_counter() - t0) / substeps * 1e6
    out = {"total": wall, "ncon": ncon / substeps, "nefc": nefc / substeps}
    for k, t in STAGES.items():
        tm = d.timer[getattr(mujoco.mjtTimer, t)]
        out[k] = tm.duration / max(tm.number, 1) * 1e6
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reach-step", type=int, default=30, help="policy step of the reach sample")
    ap.add_argument("--grasp-step", type=int, default=120, help="policy step of the grasp sample")
    ap.add_argument("--substeps", type=int, default=1000, help="timed substeps per sample")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved repeats (min counts)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if not 0 < args.reach_step < args.grasp_step or args.substeps < 1 or args.repeats < 1:
        ap.error("need 0 < --reach-step < --grasp-step, --substeps >= 1 and --repeats >= 1")
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} before", flush=True)
    env = GraspVecEnv(4, seed=args.seed)
    for e in range(4):
        env.force_start(e, obj=e, kind="normal", motion="static")
    policy = ScriptedPolicy(4)
    obs = env.reset()
    policy.reset()
    samples = {}
    for k in range(1, args.grasp_step + 1):
        obs, *_ = env.step(policy(obs))
        if k in (args.reach_step, args.grasp_step):
            phase = "reach" if k == args.reach_step else "grasp"
            samples[phase] = [env.sim.get_data(e) for e in range(4)]
    names = [s.name for s in env.specs]
    for phase, datas in samples.items():
        print(
            f"\n{phase} (policy step {args.reach_step if phase == 'reach' else args.grasp_step}),"
            " microseconds per substep"
        )
        print(
            f"{'object':22s} {'variant':15s} {'total':>6s} {'ncon':>5s} {'rows':>5s} "
            + " ".join(f"{k:>10s}" for k in STAGES)
        )
        for e, d in enumerate(datas):
            base = None
            runs = {v: [] for v in VARIANTS}
            for _ in range(args.repeats):  # variants interleaved; the fastest repeat counts
                for v in VARIANTS:
                    runs[v].append(profile(model_for(env, e, v), d, args.substeps))
            for v in VARIANTS:
                r = min(runs[v], key=lambda x: x["total"])
                base = base or r["total"]
                rel = "" if v == "default" else f"  ({r['total'] / base:.2f} of default)"
                print(
                    f"{names[env.sim.active[e]][:22]:22s} {v:15s} {r['total']:6.1f} "
                    f"{r['ncon']:5.1f} {r['nefc']:5.0f} "
                    + " ".join(f"{r[k]:10.1f}" for k in STAGES)
                    + rel
                )
    print(f"\nload average {' '.join(f'{x:.2f}' for x in os.getloadavg())} after")


if __name__ == "__main__":
    main()
