"""grasp_learning.selection: the rule that picks best/, and its replay from stored evaluations."""

from __future__ import annotations

from grasp_learning.selection import replaces_best, selected


def ev(lift, rec=None, steps=0):
    out = {"lift_success": lift, "steps": steps}
    return out | ({} if rec is None else {"close_fingers_recovered": rec})


def test_selection_breaks_lift_ties_by_close_fingers_recovery():
    # the default (tolerance 0, no key trials): the highest lift, the latest of equal ones
    assert replaces_best(ev(0.9), None, 0.9, 0.0)
    assert replaces_best(ev(0.9), ev(0.9), 0.9, 0.0)
    assert not replaces_best(ev(0.85), ev(0.9), 0.9, 0.0)
    # within the tolerance of the best lift so far, the higher recovery wins
    assert not replaces_best(ev(0.975, 0.4), ev(0.95, 0.6), 0.975, 0.025)
    assert replaces_best(ev(0.95, 0.6), ev(0.975, 0.4), 0.975, 0.025)
    assert replaces_best(ev(0.975, 0.4), ev(0.975, 0.4), 0.975, 0.025)  # equal: the later
    # a best that fell out of the tolerance band is replaced whatever its recovery
    assert replaces_best(ev(1.0, 0.1), ev(0.95, 0.9), 1.0, 0.025)
    # and no tie is judged against a lift below the best so far minus the tolerance
    assert not replaces_best(ev(0.925, 0.9), ev(0.975, 0.1), 0.975, 0.025)


def test_the_replay_picks_what_the_trainer_kept():
    # the trainer keeps the later of two evaluations tied on lift and recovery
    evals = [ev(0.6, 0.2, 1), ev(0.975, 0.8, 2), ev(0.9, 0.6, 3), ev(0.95, 0.8, 4)]
    assert selected(evals, 0.1)["steps"] == 4
    # a higher recovery within the band wins over a higher lift; outside the band it does not
    evals = [ev(0.975, 0.4, 1), ev(0.9, 0.9, 2), ev(0.85, 1.0, 3)]
    assert selected(evals, 0.1)["steps"] == 2
    assert selected(evals, 0.0)["steps"] == 1
    assert selected([], 0.1) is None
