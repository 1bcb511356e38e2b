"""policy_node: observation -> command, with the learned PPO policy or the scripted baseline.

Subscribes:
  /grasp/observation         sensor_msgs/JointState, frame_id = layout version (checked)
  /grasp/observation_layout  std_msgs/String JSON, latched (version and size checked)
  /grasp/object_info         std_msgs/String JSON, latched: episode starts (filter restarts)
Publishes:
  /grasp/command             sensor_msgs/JointState, contract.COMMAND_NAMES, normalised
                             actions in [-1, 1], stamped with the observation's (= cloud's) stamp
                             (hold commands: frame_id contract.HOLD_FRAME)
  ~/stats                    std_msgs/String JSON of the counters, every stats_period_s
  /diagnostics               diagnostic_msgs/DiagnosticArray, with the stats

Parameters select the policy ("learned": grasp_policy_node.policy.load_policy(model_dir);
"scripted": the baseline). A learned model that is missing or fails to load is a fatal error
(exit 1) with the PolicyLoadError's message, unless fallback_scripted is true. Every action goes
through the ActionFilter (as in training); at the first observation of a new episode (stamp >=
the object info's reset stamp) the policy and filter restart, the filter at the episode's
filter_start (the finger pose a key initial state holds). When no observation arrived for
obs_timeout_s of ROS time (sim time under use_sim_time), the node holds still: it publishes,
at hold_rate_hz, zero wrist velocities and the last finger targets, stamped with the current
time and marked frame_id "hold" (they answer no cloud, so a lockstep simulator never advances
on them). A forward clock jump (e.g. the simulator's atomic lift test) restarts that timeout
instead of counting as a stall; no timeout is measured before /clock runs.

The time rule (grasp_msgs_py.time_rule, docs/ros_interface.md): observations and episode starts
stamped more than stamp_tolerance_s ahead of or behind the clock are dropped and counted; older
than the newest one answered: dropped (late); the clock jumping back (a restarted simulator)
starts a new timeline. A foreign observation layout is counted and disables nothing (every
observation is checked by its own version). An observation of another layout version, or a
malformed or out-of-float32-range one, is logged (throttled), dropped and counted; a repeated
observation (same stamp, a lockstep simulator re-publishing its frame) gets the same command
again. Topic names are relative (namespaces).
"""

from __future__ import annotations

import time
from collections import deque
from pathlib import Path

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from grasp_msgs_py import (
    actions,
    contract,
    frame_trace,
    nodekit,
    obs_layout,
    qos,
    services,
    time_rule,
)
from grasp_msgs_py import convert as cv
from grasp_msgs_py.nodekit import descriptor, relative
from grasp_policy_node.action_filter import DEFAULT_CUTOFF_HZ, ActionFilter, cutoff_for

POLICIES = ("learned", "scripted")


def _episode_fields(info: dict) -> tuple[int, np.ndarray]:
    """What the policy takes from the object info: the reset stamp and the filter's start."""
    start = np.asarray(info.get("filter_start", [0.0] * actions.ACTION_SIZE), float)
    if start.shape != (actions.ACTION_SIZE,) or not np.isfinite(start).all():
        raise ValueError(f"filter_start {info.get('filter_start')!r}")
    return int(info["reset_ns"]), start


class PolicyStartError(RuntimeError):
    """The node cannot start (bad parameters or an unloadable model): main exits 1."""


def make_policy(
    kind: str, model_dir: str, fallback_scripted: bool, logger, scripted: dict | None = None
) -> tuple[object, str]:
    """(policy callable obs (E, SIZE) -> actions (E, 7), description); `scripted`: overrides
    of the baseline's BaselineParams."""
    if kind not in POLICIES:
        raise PolicyStartError(f"parameter policy={kind!r}: expected one of {', '.join(POLICIES)}")
    if kind == "learned":
        import torch

        from grasp_policy_node.policy import PolicyLoadError, action_mismatches, load_policy

        # one observation per period: a single thread skips the pool's wake-up latency
        torch.set_num_threads(1)
        try:
            try:
                pol = load_policy(model_dir)
                # one inference now: what torch builds lazily on the first call is then part
                # of the start-up heap that nodekit.run freezes, not scanned by every collection
                pol(np.zeros((1, obs_layout.SIZE)))
            except PolicyLoadError:
                raise
            except Exception as e:  # noqa: BLE001 - any load failure: named, and fallback holds
                raise PolicyLoadError(f"{model_dir}: {type(e).__name__}: {e}") from e
            card = getattr(pol, "card", {})
            for diff in action_mismatches(card):
                logger.warning(
                    f"{model_dir}: the policy was trained with another action mapping "
                    f"than the simulator node applies ({diff})"
                )
            desc = f"learned policy from {Path(model_dir).resolve()}"
            if card.get("total_steps") is not None:
                desc += f" ({card['total_steps']} steps)"
            return pol, desc
        except PolicyLoadError as e:
            if not fallback_scripted:
                raise PolicyStartError(
                    f"cannot load the learned policy: {e} (train one with grasp_train, run with "
                    "policy:=scripted, or set fallback_scripted:=true)"
                ) from e
            logger.warning(
                f"cannot load the learned policy: {e}; falling back to the scripted "
                "baseline (fallback_scripted is true)"
            )
    from grasp_policy_node.baseline import BaselineParams
    from grasp_policy_node.scripted import ScriptedPolicy

    params = BaselineParams(**(scripted or {}))
    return ScriptedPolicy(1, params), (
        f"scripted baseline (threshold {params.threshold:g} m, torque {params.torque:g} N m)"
    )


class PolicyNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("policy_node", **kwargs)
        p = self.declare_parameter
        p("policy", "learned", descriptor("learned (model_dir) or scripted (the baseline)"))
        p(
            "model_dir",
            "models/ppo_grasp",
            descriptor(
                "directory of policy.safetensors + policy.json (relative to the working directory)"
            ),
        )
        p(
            "fallback_scripted",
            False,
            descriptor(
                "use the scripted baseline when the learned model is missing or fails to load"
            ),
        )
        p(
            "obs_timeout_s",
            time_rule.WATCHDOG_S,
            descriptor(
                "hold still when no observation came for this long (ROS time s; default one "
                "watchdog period, 5 control periods)",
                0.001,
                3600.0,
                read_only=False,
            ),
        )
        p(
            "stamp_tolerance_s",
            time_rule.WATCHDOG_S,
            descriptor(
                "time rule: observations stamped further than this ahead of or behind the "
                "simulator's clock are dropped (sim s)",
                0.001,
                3600.0,
            ),
        )
        p(
            "hold_rate_hz",
            contract.POLICY_RATE_HZ,
            descriptor("rate of the hold commands while observations are stale", 0.1, 1000.0),
        )
        p(
            "action_cutoff_hz",
            0.0,
            descriptor(
                "low-pass cut-off of the actions (Hz); 0: the model card's, the filter the "
                f"policy was trained with ({DEFAULT_CUTOFF_HZ:g} Hz for the scripted baseline)",
                0.0,
                1000.0,
            ),
        )
        p(
            "action_rate_hz",
            contract.POLICY_RATE_HZ,
            descriptor(
                "rate the action filter is discretised for (= the observation rate)", 0.1, 1000.0
            ),
        )
        from grasp_policy_node.baseline import BaselineParams

        base = BaselineParams()
        p(
            "scripted_threshold",
            base.threshold,
            descriptor("scripted: hand-object distance that starts the closing (m)", 0.0, 1.0),
        )
        p(
            "scripted_torque",
            base.torque,
            descriptor("scripted: torque of each flexion motor while closing (N m)", 0.0, 10.0),
        )
        p("stats_period_s", 2.0, descriptor("period of ~/stats (wall s)", 0.1, 3600.0))
        p(
            "log_throttle_s",
            2.0,
            descriptor(
                "the same kind of bad input is logged at most once per this (wall s)", 0.0, 3600.0
            ),
        )
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        self.policy, self.description = make_policy(
            str(g("policy")),
            str(g("model_dir")),
            bool(g("fallback_scripted")),
            self.get_logger(),
            {"threshold": float(g("scripted_threshold")), "torque": float(g("scripted_torque"))},
        )
        cutoff, why = cutoff_for(float(g("action_cutoff_hz")), getattr(self.policy, "card", None))
        if why:
            self.get_logger().warning(why)
        self.filter = ActionFilter(1, cutoff, float(g("action_rate_hz")))
        self.obs_timeout_ns = int(float(g("obs_timeout_s")) * 1e9)
        self.tol_ns = int(float(g("stamp_tolerance_s")) * 1e9)
        self.timeline = time_rule.Timeline(self.tol_ns)
        self.drops = services.DropLog(self.get_logger().error, float(g("log_throttle_s")))
        self.counts = {
            "observations": 0,
            "commands": 0,
            "repeated": 0,
            "hold_commands": 0,
            "episodes": 0,
            "repeated_object_info": 0,
            "timeline_restarts": 0,
        }
        self.infer_ms: deque[float] = deque(maxlen=200)
        self.reset_ns: int | None = None
        self._info_key: tuple | None = None  # (episode, reset_ns, timeline) of the info in use
        self.filter_start = np.zeros(actions.ACTION_SIZE)
        self.episode_started = True  # until an object info says otherwise
        self.last_msg: JointState | None = None
        self.last_action = np.zeros(actions.ACTION_SIZE)
        self.last_obs_time = None  # rclpy Time of the newest observation (ROS clock)
        self.layout_ok: bool | None = None  # informative only: each observation has its version
        self._state = ""

        t = qos.TOPIC_QOS
        self.pub_cmd = self.create_publisher(
            JointState, relative(contract.COMMAND), t[contract.COMMAND]
        )
        # info and layout first: the executor takes ready subscriptions in creation order
        self.create_subscription(
            String, relative(services.OBJECT_INFO), self._on_object_info, qos.LATCHED_SUB_QOS
        )
        self.create_subscription(
            String, relative(contract.OBSERVATION_LAYOUT), self._on_layout, qos.LATCHED_SUB_QOS
        )
        self.create_subscription(
            JointState,
            relative(contract.OBSERVATION),
            self._on_observation,
            t[contract.OBSERVATION],
        )
        self._jump = nodekit.on_clock_jump(self, self._on_clock_jump)
        self._last_tick = None
        # a clock step of over 10 hold periods (and at least 1 s) is a jump, not a stall
        self.jump_ns = int(max(10.0 / float(g("hold_rate_hz")), 1.0) * 1e9)
        self.create_timer(1.0 / float(g("hold_rate_hz")), self._check_stale)  # ROS clock
        self.trace = nodekit.frame_trace(self)
        self.stats = nodekit.Stats(self, self.drops, float(g("stats_period_s")), self._stats)
        nodekit.warn_undeclared(self)
        self.get_logger().info(f"running the {self.description}")
        self._set_state("waiting for observations", f"on {contract.OBSERVATION}")

    def _set_state(self, state: str, why: str = "") -> None:
        if state != self._state:
            self._state = state
            text = f"state -> {state}" + (f": {why}" if why else "")
            # (one call site per severity: rclpy refuses a call site changing its severity)
            if state == "holding":
                self.get_logger().warning(text)
            else:
                self.get_logger().info(text)

    # ------------------------------------------------------------------ inputs
    def _on_layout(self, msg: String) -> None:
        try:
            doc = cv.msg_to_layout(msg)
        except ValueError as e:
            self.drops.drop("bad_layout", f"bad observation layout message: {e}")
            return
        ok = doc["version"] == obs_layout.VERSION and doc["size"] == obs_layout.SIZE
        if not ok:
            # another publisher's (a second robot's, an old bag's) layout: it disables nothing,
            # every observation is checked against the policy's layout by its own version
            self.drops.drop(
                "foreign_layout",
                f"observation layout {doc['version']!r} ({doc['size']} values) does not "
                f"match the policy's {obs_layout.VERSION!r} ({obs_layout.SIZE}): ignored; "
                "observations of another version are dropped one by one",
            )
        elif ok != self.layout_ok:
            self.get_logger().info(
                f"observation layout {doc['version']} ({doc['size']} values) matches the policy's"
            )
        self.layout_ok = ok

    def _on_object_info(self, msg: String) -> None:
        got = nodekit.object_info(self, msg.data, _episode_fields)
        if got is None:
            return
        info, (reset_ns, start) = got
        key = (info.get("episode"), reset_ns, self.counts["timeline_restarts"])
        if key == self._info_key:  # the simulator re-sent it: nothing new
            self.counts["repeated_object_info"] += 1
            return
        if nodekit.future_episode(self, info, reset_ns):
            return
        self._info_key = key
        self.reset_ns = reset_ns
        self.filter_start = np.clip(start, -1.0, 1.0)
        self.episode_started = False
        if self.timeline.last_ns >= reset_ns:  # the new episode's first observation came first
            self._start_episode()

    def _start_episode(self) -> None:
        self.policy.reset(np.array([0]))
        self.filter.reset()
        self.filter.lowpass.state[0] = self.filter_start
        self.last_action = self.filter_start.copy()
        self.episode_started = True
        self.counts["episodes"] += 1

    def _on_observation(self, msg: JointState) -> None:
        try:
            obs, stamp, _ = cv.msg_to_obs(msg, obs_layout.SIZE, obs_layout.VERSION)
        except ValueError as e:
            self.drops.drop(
                "bad_observation", f"dropped an observation on {contract.OBSERVATION}: {e}"
            )
            return
        ns = cv.stamp_to_ns(stamp)
        self.trace.mark(frame_trace.OBS_IN, ns)
        now = nodekit.now_ns(self)
        why = self.timeline.check(ns, now)
        if why == time_rule.REPEATED and self.last_msg is not None:  # a repeated frame
            self.counts["repeated"] += 1
            self.trace.mark(frame_trace.CMD_REPEAT, ns)
            self.last_obs_time = self.get_clock().now() if now is not None else None
            self.pub_cmd.publish(self.last_msg)
            return
        if why in (time_rule.FUTURE, time_rule.OLD):
            self.drops.drop(
                why,
                f"dropped an observation at {ns / 1e9:.3f} s: more than "
                f"{self.tol_ns / 1e9:g} s {'ahead of' if why == time_rule.FUTURE else 'behind'} "
                f"the clock ({now / 1e9:.3f} s)",
            )
            return
        if why == time_rule.LATE:
            self.drops.drop(
                "late_observation",
                f"dropped an observation at {ns / 1e9:.3f} s: "
                f"older than the last one ({self.timeline.last_ns / 1e9:.3f} s)",
            )
            return
        self.last_obs_time = self.get_clock().now() if now is not None else None
        if not self.episode_started and self.reset_ns is not None and ns >= self.reset_ns:
            self._start_episode()
        t0 = time.perf_counter()
        try:
            raw = np.asarray(self.policy(obs[None].astype(np.float64)), float).reshape(1, -1)
            if raw.shape != (1, actions.ACTION_SIZE):
                raise ValueError(f"policy returned shape {raw.shape}")
            if not np.isfinite(raw).all():
                raise FloatingPointError(f"policy returned non-finite actions {raw.tolist()}")
        except Exception as e:  # noqa: BLE001 - a failing policy call must not kill the node
            self.drops.drop("policy_error", f"policy failed: {type(e).__name__}: {e}")
            return
        action = np.clip(self.filter(raw)[0], -1.0, 1.0)
        self.infer_ms.append((time.perf_counter() - t0) * 1e3)
        out = cv.command_to_msg(action, stamp)
        self.trace.mark(frame_trace.CMD_OUT, ns)
        self.pub_cmd.publish(out)
        self.timeline.accept(ns)
        self.last_msg, self.last_action = out, action
        self.counts["observations"] += 1
        self.counts["commands"] += 1
        self._set_state("running")

    # ------------------------------------------------------------------ watchdog
    def _on_clock_jump(self, delta_ns: int, now: int | None) -> None:
        """The time rule on a clock jump: back = a new timeline (a restarted simulator), so
        nothing remembered by stamp stays; forward (the atomic lift test) = not a stall."""
        if delta_ns < 0:
            self.timeline.restart()
            self.last_msg = None
            self.counts["timeline_restarts"] += 1
            if time_rule.ahead_of(self.reset_ns, now, self.tol_ns):
                self.reset_ns = None  # the old timeline's episode
            self.get_logger().info(
                f"the clock went back by {-delta_ns / 1e9:.3f} s (a restarted simulator): "
                "following its new timeline"
            )
        elif self.timeline.clock(now):
            self.get_logger().info("forgot an observation stamp ahead of the clock")
        self.last_obs_time = None  # the next observation restarts the timeout
        self._last_tick = None

    def _check_stale(self) -> None:
        now = self.get_clock().now()
        if now.nanoseconds == 0:  # no /clock yet: nothing to measure a timeout with
            return
        last_tick, self._last_tick = self._last_tick, now
        self.timeline.clock(now.nanoseconds)
        if self.last_obs_time is None or last_tick is None:
            return
        if last_tick is not None and (now - last_tick).nanoseconds > self.jump_ns:
            # the clock jumped (the simulator's atomic lift test, a paused sim): not a stall
            self.last_obs_time = now
            return
        age = (now - self.last_obs_time).nanoseconds
        if age <= self.obs_timeout_ns:
            return
        hold = self.last_action.copy()
        hold[:3] = 0.0  # vx, vy, wyaw: the wrist stops; the fingers keep their targets
        msg = cv.command_to_msg(hold, now)
        msg.header.frame_id = contract.HOLD_FRAME  # answers no cloud: the simulator knows it
        self.pub_cmd.publish(msg)
        self.counts["hold_commands"] += 1
        self._set_state(
            "holding", f"no observation for {age / 1e9:.2f} s: wrist stopped, fingers held"
        )

    # ------------------------------------------------------------------ diagnostics
    def _stats(self) -> tuple[dict, bool, dict]:
        ms = np.asarray(self.infer_ms) if self.infer_ms else np.zeros(1)
        doc = {
            "node": self.get_name(),
            "state": self._state,
            "policy": self.description,
            **self.counts,
            "infer_ms_median": float(np.median(ms)),
            "infer_ms_max": float(ms.max()),
            "dropped": dict(self.drops.counts),
        }
        return doc, self._state != "running", {**self.counts, "dropped": doc["dropped"]}


def main(args: list[str] | None = None) -> int:
    return nodekit.run(
        PolicyNode,
        "policy_node",
        args,
        __doc__,
        "src/grasp_policy_node/config/policy_node.yaml",
        clean_errors=(PolicyStartError,),
    )


if __name__ == "__main__":
    raise SystemExit(main())
