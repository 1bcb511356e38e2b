"""Model selection in training: which periodic evaluation becomes `best/`. One rule, applied by
the trainer as it evaluates and replayed by the training report from a run's stored eval logs."""

from __future__ import annotations


def replaces_best(ev: dict, best: dict | None, max_lift: float, tolerance: float) -> bool:
    """Whether evaluation `ev` becomes best/: the best lift so far is `max_lift` (ev's
    included); an evaluation within `tolerance` of it is tied, and among tied ones the higher
    close-fingers recovery, then the later one, wins. With tolerance 0 and no key trials: the
    highest lift, the latest of equal ones (up to float rounding of the mean)."""
    tied = ev["lift_success"] >= max_lift - tolerance - 1e-9
    if best is None or best["lift_success"] < max_lift - tolerance - 1e-9:
        return tied
    rec = ev.get("close_fingers_recovered") or 0.0
    return tied and rec >= (best.get("close_fingers_recovered") or 0.0) - 1e-9


def selected(evals: list[dict], tolerance: float) -> dict | None:
    """The evaluation best/ holds after `evals` (in training order; each with `lift_success`
    and, where measured, `close_fingers_recovered`)."""
    best, max_lift = None, -1.0
    for ev in evals:
        max_lift = max(max_lift, ev["lift_success"])
        if replaces_best(ev, best, max_lift, tolerance):
            best = ev
    return best
