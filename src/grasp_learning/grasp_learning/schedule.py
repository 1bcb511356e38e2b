"""Training schedules: config values as functions of the training step, written in the config.

A recipe that needs, say, the key initial states to come in after the first grasps, or a
smaller learning rate later, says so in its config instead of in a resume with an edited file:

    "schedule": {
        "learning_rate": [[0, 3e-4], [2000000, 1e-4]],
        "env.p_close_fingers": {"points": [[0, 0.0], [1000000, 0.2]], "interp": "step"}
    }

Each entry is a list of [env step, value] breakpoints, linear in between ("interp": "linear",
the default) or holding each value until the next breakpoint ("step"), constant before the
first and after the last. The value at a step depends on nothing else, so a resumed run gets
exactly the values an uninterrupted one had (the trainer applies them at each rollout's start).
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from dataclasses import dataclass

from grasp_learning.config import (
    EXTRA_REWARD_SCALES,
    PAPER_REWARD_SCALES,
    PROBABILITIES,
    EnvConfig,
)

# trainer values a schedule may drive (TrainConfig fields)
TRAINER_KEYS = (
    "learning_rate",
    "ent_coef",
    "clip_range",
    "batch_size",
    "n_epochs",
    "reopen_anchor",
)
# trainer values that count things: whole numbers, changed in steps (interp "step")
INTEGER_KEYS = ("batch_size", "n_epochs")
# environment values read at every step or reset (EnvConfig fields)
ENV_KEYS = (*PROBABILITIES, "noise_sigma", "finger_speed_scale")
REWARD_PREFIX = "env.reward_scales."


@dataclass(frozen=True)
class Curve:
    steps: tuple[float, ...]
    values: tuple[float, ...]
    interp: str = "linear"

    def __call__(self, step: float) -> float:
        i = bisect.bisect_right(self.steps, step)
        if i == 0:
            return self.values[0]
        if i == len(self.steps):
            return self.values[-1]
        if self.interp == "step":
            return self.values[i - 1]
        s0, s1 = self.steps[i - 1], self.steps[i]
        v0, v1 = self.values[i - 1], self.values[i]
        return v0 + (v1 - v0) * (step - s0) / (s1 - s0)


def known_keys() -> list[str]:
    terms = {**PAPER_REWARD_SCALES, **EXTRA_REWARD_SCALES}
    return [
        *TRAINER_KEYS,
        *(f"env.{k}" for k in ENV_KEYS),
        *(REWARD_PREFIX + t for t in terms),
    ]


def _curve(key: str, spec) -> Curve:
    interp = "linear"
    if isinstance(spec, dict):
        bad = set(spec) - {"points", "interp"}
        if bad:
            raise ValueError(f"schedule {key!r}: unknown fields {sorted(bad)}")
        interp = spec.get("interp", "linear")
        spec = spec.get("points")
        if interp not in ("linear", "step"):
            raise ValueError(f"schedule {key!r}: interp must be 'linear' or 'step', not {interp!r}")
    if not isinstance(spec, list) or not spec:
        raise ValueError(f"schedule {key!r}: needs a non-empty list of [step, value] points")
    steps, values = [], []
    for p in spec:
        if (
            not isinstance(p, list | tuple)
            or len(p) != 2
            or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in p)
            or not all(math.isfinite(x) for x in p)
        ):
            raise ValueError(f"schedule {key!r}: point {p!r} is not a [step, value] pair")
        steps.append(float(p[0]))
        values.append(float(p[1]))
    if steps[0] < 0 or any(b <= a for a, b in zip(steps, steps[1:], strict=False)):
        raise ValueError(f"schedule {key!r}: steps must be >= 0 and increasing, got {steps}")
    lo = 0.0
    if key.startswith("env.p_") and any(not 0.0 <= v <= 1.0 for v in values):
        raise ValueError(f"schedule {key!r}: probabilities must lie in [0, 1], got {values}")
    if key in ("learning_rate", "clip_range", "env.finger_speed_scale") and any(
        v <= lo for v in values
    ):
        raise ValueError(f"schedule {key!r}: values must be positive, got {values}")
    if key in INTEGER_KEYS:
        if any(v < 1 or v != int(v) for v in values):
            raise ValueError(f"schedule {key!r}: values must be positive integers, got {values}")
        if len(values) > 1 and interp != "step":
            raise ValueError(f"schedule {key!r}: a count changes in steps: interp must be 'step'")
    if key in ("ent_coef", "reopen_anchor", "env.noise_sigma") and any(v < lo for v in values):
        raise ValueError(f"schedule {key!r}: values must be >= 0, got {values}")
    return Curve(tuple(steps), tuple(values), interp)


class Schedule:
    """The parsed `schedule` section of a training config."""

    def __init__(self, spec: dict | None = None):
        spec = spec or {}
        if not isinstance(spec, dict):
            raise ValueError("schedule must be an object of key: points")
        known = known_keys()
        bad = sorted(set(spec) - set(known))
        if bad:
            raise ValueError(f"schedule: unknown keys {bad}; known: {known}")
        self.spec = spec
        self.curves = {k: _curve(k, v) for k, v in spec.items()}

    def __bool__(self) -> bool:
        return bool(self.curves)

    def values(self, step: float) -> dict[str, float]:
        """Every scheduled value at env step `step`."""
        return {k: c(step) for k, c in self.curves.items()}

    def env_values(self, step: float) -> dict[str, float]:
        """The environment's scheduled values at `step`, keyed as `set_env_values` takes them
        (without the "env." prefix)."""
        return {k[4:]: v for k, v in self.values(step).items() if k.startswith("env.")}

    def levels(self, key: str) -> tuple[float, ...]:
        """Every value `key`'s curve takes at its points (none when it is not scheduled)."""
        c = self.curves.get(key)
        return () if c is None else c.values

    def value(self, key: str, step: float, default: float) -> float:
        c = self.curves.get(key)
        return default if c is None else c(step)


def apply_env_values(cfg: EnvConfig, values: dict[str, float]) -> None:
    """Set scheduled values (keys as `Schedule.env_values` gives them) on a running env's config."""
    fields = {f.name for f in dataclasses.fields(cfg)}
    for k, v in values.items():
        if k.startswith("reward_scales."):
            term = k.split(".", 1)[1]
            if term not in cfg.reward_scales:
                raise ValueError(f"unknown reward term {term!r}")
            cfg.reward_scales[term] = float(v)
        elif k in ENV_KEYS and k in fields:
            setattr(cfg, k, float(v))
        else:
            raise ValueError(f"not a schedulable environment value: {k!r}")


def read_env_values(cfg: EnvConfig, keys: list[str]) -> dict[str, float]:
    """The current values of `keys` (as `apply_env_values` takes them) in an env's config."""
    out = {}
    for k in keys:
        if k.startswith("reward_scales."):
            out[k] = float(cfg.reward_scales[k.split(".", 1)[1]])
        else:
            out[k] = float(getattr(cfg, k))
    return out
