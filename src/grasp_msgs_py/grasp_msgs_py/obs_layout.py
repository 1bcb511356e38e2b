"""The observation vector S = {P, q, theta, tau, d, V} (paper section III-D): the one layout.

Everything that writes or reads an observation (perception core, learning env, policy,
messages) uses these slices; a trained policy records `VERSION` and refuses a different one.
"""

from __future__ import annotations

from dataclasses import dataclass

from grasp_msgs_py import hand

VERSION = "grasp-obs-v1"
N_POINTS = 32  # downsampled object points in P


@dataclass(frozen=True)
class Field:
    name: str
    shape: tuple[int, ...]
    unit: str
    doc: str

    @property
    def size(self) -> int:
        n = 1
        for s in self.shape:
            n *= s
        return n


FIELDS: tuple[Field, ...] = (
    Field("P", (N_POINTS, 3), "m", "downsampled object points, palm frame"),
    Field("q", (len(hand.FINGER_JOINTS),), "rad", "finger joint angles (low-pass filtered)"),
    Field("theta", (1,), "rad", "wrist yaw about world z, wrapped to [-pi, pi]"),
    Field("tau", (len(hand.FINGER_MOTORS),), "1", "finger motor torques / TAU_MAX (filtered)"),
    Field("d", (hand.N_KEYPOINTS,), "m", "key point to nearest dense object point distance"),
    Field("V", (hand.N_KEYPOINTS, 3), "1", "unit vector key point -> nearest point, palm frame"),
    Field(
        "valid", (1,), "1", "fraction of P that are real points (rest padded); 0 = no object seen"
    ),
)

SLICES: dict[str, slice] = {}
_start = 0
for _f in FIELDS:
    SLICES[_f.name] = slice(_start, _start + _f.size)
    _start += _f.size
SIZE = _start
FIELD_BY_NAME = {f.name: f for f in FIELDS}


def entry_names() -> list[str]:
    """One label per vector entry, e.g. 'P[3].x', 'q.f1_prox', 'd[15]' (for messages and logs)."""
    names: list[str] = []
    axes = "xyz"
    for f in FIELDS:
        if f.name == "q":
            names += [f"q.{j}" for j in hand.FINGER_JOINTS]
        elif f.name == "tau":
            names += [f"tau.{m}" for m in hand.FINGER_MOTORS]
        elif len(f.shape) == 2:
            names += [f"{f.name}[{i}].{axes[k]}" for i in range(f.shape[0]) for k in range(3)]
        elif f.size == 1:
            names.append(f.name)
        else:
            names += [f"{f.name}[{i}]" for i in range(f.size)]
    assert len(names) == SIZE
    return names


def describe() -> dict:
    """The layout as plain data (saved in model cards and published on the layout topic)."""
    return {
        "version": VERSION,
        "size": SIZE,
        "fields": [
            {
                "name": f.name,
                "shape": list(f.shape),
                "unit": f.unit,
                "doc": f.doc,
                "start": SLICES[f.name].start,
                "stop": SLICES[f.name].stop,
            }
            for f in FIELDS
        ],
    }
