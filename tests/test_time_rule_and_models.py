"""Issue 17, the ROS-free parts: the time rule's checks, the float32 bounds of the converters,
model-file validation (every load failure one line naming the file; fallback_scripted holds)
and the warning about undeclared node parameters."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from grasp_msgs_py import convert as cv
from grasp_msgs_py import obs_layout, time_rule

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "models" / "ppo_grasp"
TOL = int(time_rule.WATCHDOG_S * 1e9)
S = 10**9


# --- the time rule ---------------------------------------------------------------------------
def test_watchdog_is_five_control_periods() -> None:
    assert time_rule.WATCHDOG_PERIODS == 5
    assert time_rule.WATCHDOG_S == pytest.approx(0.2)


def test_skew_ahead_behind_and_unknown_clock() -> None:
    assert time_rule.skew(10 * S, 10 * S, TOL) is None
    assert time_rule.skew(10 * S + TOL + 1, 10 * S, TOL) == time_rule.FUTURE
    assert time_rule.skew(10 * S - TOL - 1, 10 * S, TOL) == time_rule.OLD
    assert time_rule.skew(10**6 * S, None, TOL) is None  # no /clock yet: order checks only


def test_timeline_order_repeat_restart_and_clock() -> None:
    tl = time_rule.Timeline(TOL)
    assert tl.check(S, S) is None
    tl.accept(S)
    assert tl.check(S, S) == time_rule.REPEATED
    assert tl.check(S - 1, S) == time_rule.LATE
    assert tl.check(10**6 * S, S) == time_rule.FUTURE  # never reaches the state
    assert tl.last_ns == S
    # a stamp accepted while the clock was unknown is forgotten once the clock says it is ahead
    tl.accept(10**6 * S)
    assert tl.clock(S) and tl.last_ns == -1 and tl.check(S, S) is None
    tl.accept(87 * S)
    tl.restart()  # the clock jumped back: a restarted simulator's stamps are new again
    assert tl.check(int(0.04 * S), int(0.04 * S)) is None


def test_command_age_and_effective_timeout() -> None:
    now = 5 * S
    assert time_rule.command_age_ok(now, now, TOL) is None
    assert time_rule.command_age_ok(now + 1, now, TOL) == time_rule.FUTURE
    assert time_rule.command_age_ok(now - TOL - 1, now, TOL) == time_rule.OLD
    assert time_rule.effective_command_timeout(0.2, 1) == pytest.approx(0.2)
    assert time_rule.effective_command_timeout(0.2, 10) == pytest.approx(0.44)


# --- values beyond float32 (checked after the cast) ------------------------------------------
@pytest.mark.parametrize("big", [1e30, 1e39, 1e300])
def test_observation_beyond_float32_is_refused(big: float) -> None:
    vec = np.zeros(obs_layout.SIZE)
    vec[7] = big
    msg = cv.obs_to_msg(vec, 1.0, obs_layout.VERSION)
    with pytest.raises(ValueError, match=r"beyond .* at indices \[7\]"):
        cv.msg_to_obs(msg, obs_layout.SIZE, obs_layout.VERSION)


@pytest.mark.parametrize("big", [1e30, 3e38])
def test_cloud_beyond_range_is_refused(big: float) -> None:
    xyz = np.array([[0.3, 0.0, 0.05], [big, 0.0, 0.0], [np.nan, np.nan, np.nan]])
    rgb = np.zeros((3, 3), np.uint8)
    msg = cv.cloud_to_msg(xyz, rgb, "world", 1.0)
    with pytest.raises(ValueError, match="1 point"):
        cv.msg_to_cloud(msg, max_abs=cv.MAX_CLOUD_COORD)  # as perception_node reads clouds
    assert cv.msg_to_cloud(msg)[0].shape == (2, 3)  # the converter alone does not judge
    ok = cv.cloud_to_msg(xyz[[0, 2]], rgb[:2], "world", 1.0)  # NaN points stay allowed
    assert cv.msg_to_cloud(ok, max_abs=cv.MAX_CLOUD_COORD)[0].shape == (1, 3)


# --- model files -----------------------------------------------------------------------------
needs_model = pytest.mark.skipif(
    not (MODEL / "policy.json").is_file(), reason=f"no shipped model in {MODEL}"
)


def _copy(tmp_path: Path) -> Path:
    dst = tmp_path / "model"
    shutil.copytree(MODEL, dst)
    return dst


def _edit_tensors(model: Path, **changes) -> None:
    from safetensors.torch import load_file, save_file

    t = load_file(str(model / "policy.safetensors"))
    for k, f in changes.items():
        t[k.replace("__", ".")] = f(t[k.replace("__", ".")])
    save_file(t, str(model / "policy.safetensors"))


def _edit_card(model: Path, f) -> None:
    card = json.loads((model / "policy.json").read_text())
    (model / "policy.json").write_text(json.dumps(f(card)))


def _load_error(model: Path) -> str:
    from grasp_policy_node.policy import LearnedPolicy, PolicyLoadError

    with pytest.raises(PolicyLoadError) as e:
        LearnedPolicy(model)
    msg = str(e.value)
    assert "\n" not in msg and str(model) in msg, msg  # one line, naming the file
    return msg


def _set(card: dict, path: str, value) -> dict:
    *head, last = path.split(".")
    d = card
    for k in head:
        d = d.setdefault(k, {})
    d[last] = value
    return card


@needs_model
@pytest.mark.parametrize(
    ("tensors", "card", "words"),
    [
        ({"obs_rms__var": lambda v: v[:-3]}, None, ["obs_rms.var", "shape"]),
        ({"obs_rms__mean": lambda v: v[:10]}, None, ["obs_rms.mean", "shape"]),
        ({"obs_rms__var": lambda v: v * 0 - 1.0}, None, ["obs_rms.var", "negative"]),
        ({"actor__0__weight": lambda w: w * float("nan")}, None, ["actor.0.weight", "non-finite"]),
        ({"actor__4__bias": lambda b: b[:3]}, None, ["actor.4.bias", "shape"]),
        (None, lambda c: [1, 2, 3], ["JSON object"]),
        (None, lambda c: _set(c, "actor.activation", "gelu"), ["actor.activation", "gelu"]),
        (None, lambda c: _set(c, "actor.hidden", ["256"]), ["actor.hidden"]),
        (None, lambda c: _set(c, "actor", "mlp"), ["actor", "an object"]),
        (None, lambda c: _set(c, "normalize.clip_obs", "10"), ["normalize.clip_obs"]),
        (None, lambda c: _set(c, "normalize.epsilon", -1.0), ["normalize.epsilon"]),
        (None, lambda c: _set(c, "normalize", [10]), ["normalize", "an object"]),
    ],
)
def test_bad_model_files_fail_at_load_naming_the_file(tmp_path, tensors, card, words) -> None:
    model = _copy(tmp_path)
    if tensors:
        _edit_tensors(model, **tensors)
    if card:
        _edit_card(model, card)
    msg = _load_error(model)
    for w in words:
        assert w in msg, msg


@needs_model
def test_garbage_weights_and_missing_files(tmp_path) -> None:
    model = _copy(tmp_path)
    (model / "policy.safetensors").write_bytes(b"\x00" * 64)
    assert "corrupt weights" in _load_error(model)
    (model / "policy.safetensors").unlink()
    assert "weights not found" in _load_error(model)


@needs_model
def test_fallback_scripted_holds_for_every_load_failure(tmp_path) -> None:
    import logging

    from grasp_policy_node import policy_node

    model = _copy(tmp_path)
    _edit_card(model, lambda c: _set(c, "normalize.clip_obs", "ten"))
    log = logging.getLogger("test_fallback")
    pol, desc = policy_node.make_policy("learned", str(model), True, log)
    assert desc.startswith("scripted baseline"), desc
    with pytest.raises(policy_node.PolicyStartError, match="clip_obs"):
        policy_node.make_policy("learned", str(model), False, log)
    # a failure that is no PolicyLoadError of its own (a directory where the card should be)
    (model / "policy.json").unlink()
    (model / "policy.json").mkdir()
    pol, desc = policy_node.make_policy("learned", str(model), True, log)
    assert desc.startswith("scripted baseline"), desc


@needs_model
def test_the_shipped_model_still_loads_and_acts() -> None:
    from grasp_policy_node.policy import LearnedPolicy

    pol = LearnedPolicy(MODEL)
    a = pol(np.zeros((2, obs_layout.SIZE)))
    assert a.shape == (2, 7) and np.isfinite(a).all()


# --- undeclared parameters -------------------------------------------------------------------
def test_undeclared_parameter_is_a_clear_warning() -> None:
    from grasp_msgs_py import nodekit

    class FakeNode:
        _parameters = {"model_dir": 1, "policy": 2, "use_sim_time": 3}
        _parameter_overrides = {"model": 1, "policy": 2}
        warnings: list[str] = []

        def get_name(self) -> str:
            return "policy_node"

        def get_logger(self):
            return self

        def warning(self, text: str) -> None:
            self.warnings.append(text)

    node = FakeNode()
    assert nodekit.warn_undeclared(node) == ["model"]
    (text,) = node.warnings
    assert "'model' is not a parameter of policy_node" in text and "model_dir" in text, text


def test_help_does_not_start_a_node(capsys) -> None:
    from grasp_msgs_py import nodekit

    assert nodekit.help_requested(["sim_node", "--help"], "sim_node: doc", "sim_node.yaml")
    assert "sim_node: doc" in capsys.readouterr().out
    assert not nodekit.help_requested(["sim_node", "--ros-args", "-h"], "doc", "f")
    assert not nodekit.help_requested(["sim_node"], "doc", "f")


# --- the action filter a node runs a policy with ---------------------------------------------
def test_action_cutoff_comes_from_the_model_card() -> None:
    from grasp_policy_node.action_filter import DEFAULT_CUTOFF_HZ, cutoff_for

    card = {"config": {"env": {"action_cutoff_hz": 4.0}}}
    assert cutoff_for(0.0, card) == (4.0, None)  # the parameter's default: what training used
    assert cutoff_for(0.0, None) == (DEFAULT_CUTOFF_HZ, None)  # the scripted baseline
    hz, why = cutoff_for(2.0, card)  # the user's choice stands, with a warning
    assert hz == 2.0 and "trained with a 4 Hz action filter" in why
    assert cutoff_for(4.0, card) == (4.0, None)
    for bad in ("fast", -1.0, float("nan"), None):  # a card's unusable value: the default
        assert cutoff_for(0.0, {"config": {"env": {"action_cutoff_hz": bad}}})[0] == (
            DEFAULT_CUTOFF_HZ
        )
    shipped = json.loads((REPO / "models" / "ppo_grasp" / "policy.json").read_text())
    assert cutoff_for(0.0, shipped)[0] == shipped["config"]["env"]["action_cutoff_hz"]
