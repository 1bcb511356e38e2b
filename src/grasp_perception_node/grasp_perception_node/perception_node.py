"""perception_node: both cameras' clouds + /joint_states -> the observation vector S.

Subscribes:
  /grasp/camera_{1,2}/points  sensor_msgs/PointCloud2 (world frame, x y z rgb), best effort
  /joint_states               sensor_msgs/JointState, hand.ALL_JOINTS (position and effort)
  /grasp/object_info          std_msgs/String JSON, latched: object colour and episode starts
Publishes (each stamped with the clouds' stamp):
  /grasp/observation          sensor_msgs/JointState, frame_id = obs_layout.VERSION
  /grasp/observation_layout   std_msgs/String JSON, latched (obs_layout.describe() + names)
  /grasp/downsampled_points   sensor_msgs/PointCloud2, the 32 points P (world frame)
  /grasp/keypoint_markers     visualization_msgs/MarkerArray (key points, nearest points)
  ~/stats                     std_msgs/String JSON of the counters, every stats_period_s
  /diagnostics                diagnostic_msgs/DiagnosticArray, with the stats

The two clouds of one instant are paired by exact stamp equality, and joined with the joint
state of that same stamp (the simulator publishes both at each control-period end); a pair
whose joint state was lost uses the newest older one (counted as inexact). A pair repeated with
an already processed stamp (a lockstep simulator re-publishing its frame) re-publishes the cached
observation, so the filters advance once per instant. At the first pair of a new episode
(stamp >= the object info's reset stamp) the low-pass filters restart at that joint state, as
the offline environment does at its reset. The core is grasp_perception_node.observation
.Perception with one environment; Eq. 7 noise by parameter noise_sigma (0 = off), seeded by
noise_seed. Bad input (missing fields, no colour, wrong frame, unknown or missing joint names,
non-finite values, coordinates beyond convert.MAX_CLOUD_COORD) is logged (throttled), dropped
and counted; nothing crashes the node.

The time rule (grasp_msgs_py.time_rule, docs/ros_interface.md): clouds, joint states and
episode starts stamped more than stamp_tolerance_s ahead of or behind the clock are dropped and
counted; complete pairs are processed oldest stamp first, and one waits for its joint state at
most stamp_tolerance_s of sim time, so no pair blocks the frames behind it; the clock jumping
back (a restarted simulator) forgets everything remembered by stamp. Names are relative.
"""

from __future__ import annotations

import time
from collections import OrderedDict, deque

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from grasp_msgs_py import contract, frame_trace, hand, nodekit, obs_layout, qos, services, time_rule
from grasp_msgs_py import convert as cv
from grasp_msgs_py.nodekit import descriptor, relative
from grasp_perception_node.filters import DEFAULT_CUTOFFS
from grasp_perception_node.observation import Perception
from grasp_perception_node.segmentation import COLOR_TOL, rgb8

_JS_INDEX = {n: i for i, n in enumerate(hand.ALL_JOINTS)}
_FINGER = [_JS_INDEX[n] for n in hand.FINGER_JOINTS]
_WRIST = [_JS_INDEX[n] for n in hand.WRIST_JOINTS]
_MOTOR = [_JS_INDEX[n] for n in hand.MOTOR_JOINTS]  # efforts = finger motor torques
MAX_PENDING = 8  # unpaired cloud instants kept
JS_HISTORY = 64  # joint states kept for pairing (0.64 s at 100 Hz)


def _same_episode(a: dict, b: dict) -> bool:
    """Two object infos of the same episode (a re-sent latched message)."""
    return (a.get("episode"), a.get("reset_ns"), a.get("object")) == (
        b.get("episode"),
        b.get("reset_ns"),
        b.get("object"),
    )


def _episode_fields(info: dict) -> tuple[int, np.ndarray]:
    """What perception takes from the object info: the reset stamp and the object's colour."""
    rgba = info["object"]["rgba"]
    rgb = rgb8(rgba)
    if rgb.shape != (3,):
        raise ValueError(f"rgba {rgba!r} is not 3 or 4 numbers")
    return int(info["reset_ns"]), rgb


class PerceptionNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("perception_node", **kwargs)
        p = self.declare_parameter
        p(
            "noise_sigma",
            0.0,
            descriptor("Eq. 7 noise sigma on the raw merged cloud (m); 0 = off", 0.0, 0.1),
        )
        p("noise_seed", 0, descriptor("seed of the noise stream"))
        p(
            "filter_rate_hz",
            contract.CLOUD_RATE_HZ,
            descriptor(
                "rate the q / tau low-pass filters are discretised for (= the cloud rate)",
                0.1,
                1000.0,
            ),
        )
        p(
            "q_cutoff_hz",
            DEFAULT_CUTOFFS["q"],
            descriptor("cut-off of the finger-angle filter", 0.01, 1000.0),
        )
        p(
            "tau_cutoff_hz",
            DEFAULT_CUTOFFS["tau"],
            descriptor("cut-off of the torque filter", 0.01, 1000.0),
        )
        p("color_tol", COLOR_TOL, descriptor("segmentation: max per-channel colour difference"))
        p(
            "publish_debug",
            True,
            descriptor(
                "publish the 32-point cloud and key-point markers (only while someone subscribes)"
            ),
        )
        p(
            "stamp_tolerance_s",
            time_rule.WATCHDOG_S,
            descriptor(
                "time rule: clouds, joint states and episode starts stamped further than this "
                "ahead of or behind the simulator's clock are dropped, and a cloud pair waits "
                "at most this long of sim time for its joint state (sim s)",
                0.001,
                3600.0,
            ),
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
        sigma = float(g("noise_sigma"))
        self.core_args = dict(
            noise_sigma=sigma,
            rng=np.random.default_rng(int(g("noise_seed"))) if sigma > 0 else None,
            rate_hz=float(g("filter_rate_hz")),
            cutoffs={"q": float(g("q_cutoff_hz")), "tau": float(g("tau_cutoff_hz"))},
            color_tol=int(g("color_tol")),
        )
        self.perception: Perception | None = None
        self.publish_debug = bool(g("publish_debug"))
        self.drops = services.DropLog(self.get_logger().error, float(g("log_throttle_s")))
        self.counts = {
            "pairs": 0,
            "observations": 0,
            "repeated": 0,
            "inexact_joint_state": 0,
            "episodes": 0,
            "waiting_for_object_info": 0,
            "old_episode_clouds": 0,
            "repeated_object_info": 0,
            "timeline_restarts": 0,
        }
        self.tol_ns = int(float(g("stamp_tolerance_s")) * 1e9)
        self.timeline = time_rule.Timeline(self.tol_ns)  # the newest processed cloud stamp
        self.proc_ms: deque[float] = deque(maxlen=200)

        self.info: dict | None = None
        self.reset_ns: int | None = None  # the current episode's first stamp
        self._prev_info: tuple[dict | None, int | None] = (None, None)  # before the current one
        self._info_timeline = 0  # the timeline the info in use came in
        self.episode_started = False
        self.pending: OrderedDict[int, dict[int, tuple]] = OrderedDict()  # stamp -> cam -> cloud
        self.ready: dict[int, tuple] = {}  # complete pairs awaiting a JS, processed oldest first
        self.js: deque[tuple[int, np.ndarray, np.ndarray]] = deque(maxlen=JS_HISTORY)
        self.last_msg: JointState | None = None
        self._state = ""

        t = qos.TOPIC_QOS
        self.pub_obs = self.create_publisher(
            JointState, relative(contract.OBSERVATION), t[contract.OBSERVATION]
        )
        self.pub_layout = self.create_publisher(
            String, relative(contract.OBSERVATION_LAYOUT), t[contract.OBSERVATION_LAYOUT]
        )
        self.pub_points = self.create_publisher(
            PointCloud2, relative(contract.DOWNSAMPLED_POINTS), t[contract.DOWNSAMPLED_POINTS]
        )
        self.pub_markers = self.create_publisher(
            MarkerArray, relative(contract.KEYPOINT_MARKERS), t[contract.KEYPOINT_MARKERS]
        )
        self.pub_layout.publish(cv.layout_to_msg(obs_layout.describe(), obs_layout.entry_names()))
        # object info first: of messages ready together the executor takes the subscriptions in
        # creation order, so a reset's info (published just before its first frame) comes first
        self.create_subscription(
            String, relative(services.OBJECT_INFO), self._on_object_info, qos.LATCHED_SUB_QOS
        )
        for ci, topic in enumerate(contract.CAMERA_POINTS):
            self.create_subscription(
                PointCloud2, relative(topic), lambda m, ci=ci: self._on_cloud(ci, m), t[topic]
            )
        self.create_subscription(
            JointState,
            relative(contract.JOINT_STATES),
            self._on_joint_state,
            t[contract.JOINT_STATES],
        )
        self._jump = nodekit.on_clock_jump(self, self._on_clock_jump)
        self.trace = nodekit.frame_trace(self)
        self.stats = nodekit.Stats(self, self.drops, float(g("stats_period_s")), self._stats)
        # the time rule's expiries (pairs waiting for a joint state, state ahead of the clock)
        self.create_timer(0.1, self._on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        nodekit.warn_undeclared(self)
        self._set_state("waiting for object info", f"on {services.OBJECT_INFO}")

    def _set_state(self, state: str, why: str = "") -> None:
        if state != self._state:
            self._state = state
            self.get_logger().info(f"state -> {state}" + (f": {why}" if why else ""))

    # ------------------------------------------------------------------ inputs
    def _on_object_info(self, msg: String) -> None:
        got = nodekit.object_info(self, msg.data, _episode_fields)
        if got is None:
            return
        info, (reset_ns, rgb) = got
        if (
            self.info is not None
            and _same_episode(info, self.info)
            and self._info_timeline == self.counts["timeline_restarts"]
        ):
            self.counts["repeated_object_info"] += 1  # the simulator re-sent it: nothing new
            return
        if nodekit.future_episode(self, info, reset_ns):
            return
        if self.timeline.last_ns >= reset_ns:
            self.drops.drop(
                "late_episode_info",
                f"the object info of episode "
                f"{info.get('episode')} came after its first frame "
                f"({reset_ns / 1e9:.3f} s): its filters restart one frame late",
            )
        self._prev_info = (self.info, self.reset_ns)
        self._use_info(info, reset_ns, rgb)
        self.get_logger().info(
            f"episode {info.get('episode')}: {info['object'].get('name')} (rgb {rgb.tolist()}) "
            f"from {reset_ns / 1e9:.3f} s"
        )

    def _use_info(self, info: dict, reset_ns: int | None, rgb: np.ndarray) -> None:
        self.info = info
        self._info_timeline = self.counts["timeline_restarts"]
        self.reset_ns = reset_ns
        self.episode_started = False
        if self.perception is None:
            self.perception = Perception(1, rgb, **self.core_args)
        else:
            self.perception.set_object_color(rgb)
        # clouds of the old episode still waiting are worthless now
        if reset_ns is not None:
            for ns in [k for k in self.pending if k < reset_ns]:
                del self.pending[ns]
            for ns in [k for k in self.ready if k < reset_ns]:
                del self.ready[ns]
        self._set_state(
            "running",
            f"episode {info.get('episode')}: {info['object'].get('name')} rgb {rgb.tolist()}",
        )

    # ------------------------------------------------------------------ the time rule
    def _on_clock_jump(self, delta_ns: int, now: int | None) -> None:
        if delta_ns < 0:
            self._new_timeline(
                f"the clock went back by {-delta_ns / 1e9:.3f} s (a restarted simulator)", now
            )
        self._expire(now)

    def _new_timeline(self, why: str, now: int | None) -> None:
        """Forget everything remembered by stamp: it belongs to a timeline that ended."""
        self.timeline.restart()
        self.last_msg = None
        self.pending.clear()
        self.ready.clear()
        self.js.clear()
        self.counts["timeline_restarts"] += 1
        if time_rule.ahead_of(self.reset_ns, now, self.tol_ns):
            # the old timeline's episode start: the first frame of the new one restarts the
            # filters (the new simulator's latched object info follows with its own)
            self.reset_ns, self.episode_started = 0, False
        self.get_logger().info(f"{why}: following the new timeline")

    def _expire(self, now: int | None) -> None:
        """State ahead of the clock is cleared (it came while the clock was unknown)."""
        if now is None:
            return
        if self.timeline.clock(now):
            self.last_msg = None
            self.get_logger().info("forgot a cloud stamp ahead of the clock")
        if time_rule.ahead_of(self.reset_ns, now, self.tol_ns):
            self.drops.drop(
                "future_episode_info",
                f"an episode start at {self.reset_ns / 1e9:.3f} s is ahead of the clock "
                f"({now / 1e9:.3f} s): back to the previous object info",
            )
            info, reset_ns = self._prev_info
            self._prev_info = (None, None)  # reverted once: a second time clears the start
            if info is None or time_rule.ahead_of(reset_ns, now, self.tol_ns):
                self.reset_ns = None
            else:
                self._use_info(info, reset_ns, rgb8(info["object"]["rgba"]))
        for ns in [k for k in self.pending if k < now - self.tol_ns]:
            del self.pending[ns]
            self.drops.drop(
                "unpaired_cloud", f"an instant at {ns / 1e9:.3f} s lacks a camera's cloud: skipped"
            )

    def _on_tick(self) -> None:
        self._expire(nodekit.now_ns(self))
        self._drain()

    # ------------------------------------------------------------------ inputs
    def _on_joint_state(self, msg: JointState) -> None:
        try:
            j = cv.msg_to_joints(msg, hand.ALL_JOINTS)
            if j["position"] is None or j["effort"] is None:
                raise ValueError("JointState needs position and effort values")
            pos, eff = j["position"], j["effort"]
            if not (np.isfinite(pos).all() and np.isfinite(eff).all()):
                raise ValueError("JointState has non-finite position or effort values")
            if (np.abs(pos) > cv.MAX_CLOUD_COORD).any() or (np.abs(eff) > 1e6).any():
                raise ValueError("JointState has values out of range (float32 overflow)")
        except ValueError as e:
            self.drops.drop(
                "bad_joint_state", f"dropped a joint state on {contract.JOINT_STATES}: {e}"
            )
            return
        ns = cv.stamp_to_ns(msg.header.stamp)
        self.trace.mark(frame_trace.JS_IN, ns)
        now = nodekit.now_ns(self)
        why = time_rule.skew(ns, now, self.tol_ns)
        if why is not None:
            self.drops.drop(
                f"joint_state_{why}",
                f"dropped a joint state at {ns / 1e9:.3f} s: more than {self.tol_ns / 1e9:g} s "
                f"{'ahead of' if why == time_rule.FUTURE else 'behind'} the clock",
            )
            return
        if self.js and ns < self.js[-1][0]:  # time went back: an old or restarted source
            self.js.clear()
        self.js.append((ns, pos, eff))
        self._drain()

    def _on_cloud(self, cam: int, msg: PointCloud2) -> None:
        topic = contract.CAMERA_POINTS[cam]
        try:
            if msg.header.frame_id != contract.WORLD_FRAME:
                raise ValueError(
                    f"frame_id {msg.header.frame_id!r}, expected "
                    f"{contract.WORLD_FRAME!r} (no TF lookup here)"
                )
            xyz, rgb = cv.msg_to_cloud(msg, max_abs=cv.MAX_CLOUD_COORD)
            if rgb is None:
                raise ValueError("PointCloud2 has no rgb/rgba field: colour segmentation needs it")
        except (ValueError, TypeError, KeyError) as e:
            self.drops.drop("bad_cloud", f"dropped a cloud on {topic}: {e}")
            return
        ns = cv.stamp_to_ns(msg.header.stamp)
        self.trace.mark(frame_trace.CLOUD_IN[cam], ns)
        now = nodekit.now_ns(self)
        why = self.timeline.check(ns, now)
        if why == time_rule.REPEATED and self.last_msg is not None:
            # a re-published frame: answer it again with the same observation
            if cam == 0:
                self.counts["repeated"] += 1
                self.trace.mark(frame_trace.OBS_REPEAT, ns)
                self.pub_obs.publish(self.last_msg)
            return
        if why in (time_rule.FUTURE, time_rule.OLD):
            self.drops.drop(
                why,
                f"dropped a cloud on {topic}: stamp {ns / 1e9:.3f} s is more than "
                f"{self.tol_ns / 1e9:g} s {'ahead of' if why == time_rule.FUTURE else 'behind'} "
                f"the clock ({now / 1e9:.3f} s)",
            )
            return
        if why == time_rule.LATE:
            self.drops.drop(
                "late_cloud",
                f"dropped a cloud on {topic}: stamp "
                f"{ns / 1e9:.3f} s is older than the last processed "
                f"{self.timeline.last_ns / 1e9:.3f} s",
            )
            return
        if self.reset_ns is not None and ns < self.reset_ns:
            self.counts["old_episode_clouds"] += 1  # of an episode already replaced
            return
        slot = self.pending.setdefault(ns, {})
        slot[cam] = (xyz, rgb)
        if len(slot) == len(contract.CAMERA_POINTS):
            del self.pending[ns]
            self.ready[ns] = tuple(slot[c] for c in range(len(contract.CAMERA_POINTS)))
            self._drain()
        while len(self.pending) > MAX_PENDING:
            old, _ = self.pending.popitem(last=False)
            self.drops.drop(
                "unpaired_cloud", f"an instant at {old / 1e9:.3f} s lacks a camera's cloud: skipped"
            )

    # ------------------------------------------------------------------ processing
    def _joint_state_for(self, ns: int) -> tuple[tuple | None, bool]:
        """(joint state at stamp ns or the newest older one, exact?), or (None, False) while
        the one for ns may still come."""
        older = None
        for entry in reversed(self.js):
            if entry[0] == ns:
                return entry, True
            if entry[0] < ns:
                older = entry
                break
        if self.js and self.js[-1][0] > ns:  # newer states exist: the exact one is lost
            return older, False
        return None, False

    def _drain(self) -> None:
        """Process the complete pairs oldest stamp first (so a pair stamped ahead of the
        simulator never blocks the real frames: head-of-line), each with its joint state; a
        pair whose joint state has not come within the tolerance of sim time is dropped."""
        while self.ready:
            ns = min(self.ready)
            clouds = self.ready[ns]
            if self.perception is None:  # at startup, before the latched info is matched
                del self.ready[ns]
                self.counts["waiting_for_object_info"] += 1
                if self.counts["waiting_for_object_info"] == 1:
                    self.get_logger().info(
                        f"waiting for the object info on "
                        f"{services.OBJECT_INFO}: clouds are skipped until "
                        "the object's colour is known"
                    )
                continue
            if ns <= self.timeline.last_ns:  # a newer pair was processed meanwhile
                del self.ready[ns]
                continue
            js, exact = self._joint_state_for(ns)
            if js is None:
                now = nodekit.now_ns(self)
                if self.js and self.js[-1][0] > ns:  # nothing older either
                    why = "no joint state at or before it"
                elif now is not None and now - ns > self.tol_ns:
                    why = f"its joint state did not come within {self.tol_ns / 1e9:g} s"
                else:
                    return  # wait for the joint state of this instant
                del self.ready[ns]
                self.drops.drop(
                    "no_joint_state", f"dropped a cloud pair at {ns / 1e9:.3f} s: {why}"
                )
                continue
            del self.ready[ns]
            if not exact:
                self.counts["inexact_joint_state"] += 1
            try:
                self._process(ns, clouds, js)
            except Exception as e:  # noqa: BLE001 - a bad frame must not stop the node
                if not self.context.ok():  # shutting down: the publishers are gone, not the frame
                    return
                self.drops.drop(
                    "processing_error",
                    f"perception failed on the frame at {ns / 1e9:.3f} s: {type(e).__name__}: {e}",
                )

    def _process(self, ns: int, clouds: tuple, js: tuple) -> None:
        t0 = time.perf_counter()
        _, pos, eff = js
        q = pos[_FINGER]
        wrist = pos[_WRIST]
        tau = eff[_MOTOR] / hand.TAU_MAX
        if self.reset_ns is not None and ns >= self.reset_ns and not self.episode_started:
            self.perception.reset([0], q, tau)
            self.episode_started = True
            self.counts["episodes"] += 1
        xyz = np.concatenate([c[0] for c in clouds])[None]
        rgb = np.concatenate([c[1] for c in clouds])[None]
        res = self.perception.process(xyz, rgb, None, q, wrist, tau)
        vec = np.asarray(res.obs[0])
        if not (np.isfinite(vec).all() and (np.abs(vec) <= cv.MAX_OBS_ABS).all()):
            self.timeline.accept(ns)  # the frame is consumed: its repeats are not retried
            self.drops.drop(
                "non_finite_observation",
                f"the observation of the frame at {ns / 1e9:.3f} s is not finite or out of "
                "range: not published",
            )
            return
        for old in [k for k in self.pending if k < ns]:  # can no longer be completed in order
            del self.pending[old]
        stamp = cv.stamp_from_ns(ns)
        msg = cv.obs_to_msg(vec, stamp, obs_layout.VERSION)
        self.trace.mark(frame_trace.OBS_OUT, ns)
        self.pub_obs.publish(msg)
        self.timeline.accept(ns)
        self.last_msg = msg
        self.counts["pairs"] += 1
        self.counts["observations"] += 1
        if self.publish_debug:
            if self.pub_points.get_subscription_count() > 0:
                n = int(res.n_valid[0])
                pts = res.points[0, :n]
                colour = np.broadcast_to(self.perception.obj_rgb[0], pts.shape).astype(np.uint8)
                self.pub_points.publish(
                    cv.cloud_to_msg(pts, colour, contract.DOWNSAMPLED_FRAME, stamp)
                )
            if self.pub_markers.get_subscription_count() > 0:
                self.pub_markers.publish(
                    cv.keypoint_markers(
                        res.keypoints[0], res.nearest[0], contract.MARKER_FRAME, stamp
                    )
                )
        self.proc_ms.append((time.perf_counter() - t0) * 1e3)

    # ------------------------------------------------------------------ diagnostics
    def _stats(self) -> tuple[dict, bool, dict]:
        ms = np.asarray(self.proc_ms) if self.proc_ms else np.zeros(1)
        doc = {
            "node": self.get_name(),
            "state": self._state,
            **self.counts,
            "process_ms_median": float(np.median(ms)),
            "process_ms_max": float(ms.max()),
            "dropped": dict(self.drops.counts),
        }
        return doc, self._state != "running", {**self.counts, "dropped": doc["dropped"]}


def main(args: list[str] | None = None) -> int:
    return nodekit.run(
        PerceptionNode,
        "perception_node",
        args,
        __doc__,
        "src/grasp_perception_node/config/perception_node.yaml",
    )


if __name__ == "__main__":
    raise SystemExit(main())
