"""sim_node: the MuJoCo simulator (grasp_sim_node.sim.GraspSim, one environment) on ROS 2.

The episode itself (its start, the secured-grasp tracker, disturbances, the lift test's record)
is grasp_sim_node.episode, the same code the learning env and the trial runner run; this node
keeps the clock and the lockstep, converts messages and publishes.

Publishes (all on simulated time; everything of one instant carries that instant's stamp):
  /clock                          rosgraph_msgs/Clock          every joint-state tick
  /joint_states                   sensor_msgs/JointState       hand.ALL_JOINTS; effort = the PD
                                  layer's generalised actuator forces (qfrc_actuator), so the
                                  efforts of hand.MOTOR_JOINTS are the four finger motor
                                  torques
  /grasp/palm_pose, /grasp/object_pose (ground truth)   geometry_msgs/PoseStamped, world frame
  /grasp/camera_{1,2}/points      sensor_msgs/PointCloud2      world frame, x y z rgb
  /grasp/camera_{1,2}/camera_info sensor_msgs/CameraInfo       camera_N_optical
  /grasp/object_info              std_msgs/String JSON, latched: the episode's object and start
  /grasp/contact_state            std_msgs/String JSON per control step: contacts, secured grasp,
                                  the last disturbance and whether a push is armed
  ~/stats                         std_msgs/String JSON of the counters, every stats_period_s
Subscribes: /grasp/command (sensor_msgs/JointState of normalised actions, contract.COMMAND_NAMES)
Services: /grasp/reset, /grasp/disturb, /grasp/lift_test (rcl_interfaces/srv/SetParameters as
  typed argument lists, see grasp_msgs_py.services), /grasp/step (std_srvs/srv/Trigger).
  A push armed through /grasp/disturb (`within`) fires at the end of the first control period
  whose hand is within that distance of the object (grasp_sim_node.reactive, the trial runner's
  trigger), so it lands at the same control step however the caller is timed.

Timing: the physics advances in joint-state ticks (5 substeps of 2 ms at 100 Hz); a control
period is 20 substeps (25 Hz). A command is applied at the start of a period (as in the offline
environment: filter -> actions.to_physical -> set_command -> step), clouds are cast at its end.
Free-running (lockstep false), ticks are paced to real_time_factor (0: as fast as possible);
with lockstep true, one period runs per /grasp/step call, or, with lockstep_on_command, per
command answering the latest cloud (stamp equality), still capped by real_time_factor. A lockstep
sim that gets no answer within lockstep_wait_s re-publishes its latest frame (same stamps).
Commands and the time rule (grasp_msgs_py.time_rule, docs/ros_interface.md): a command whose
stamp is ahead of the simulator's time (it answers no cloud ever published) or older than
command_timeout_s is dropped and counted; a hold command (header.frame_id "hold") is counted and
never answers a cloud. Watchdog, free-running and lockstep alike: when the command for the coming
control period answers no cloud of the last command_timeout_s (default 5 control periods), the
wrist velocities are zeroed and the fingers hold where their motors are, counted as
watchdog_holds.

Names are relative (a stack in /robot1 publishes /robot1/grasp/...); /clock stays absolute and a
namespaced stack remaps it. Objects are prepared (mesh loading and processing) outside the
simulator's lock while the loop goes on; at most sim_cache_size simulators are kept.

A reset's `interaction_s` ends the interaction there (the trial runner's 8 s): a lockstep
simulator then advances no further (/grasp/step is refused) and a free-running one holds the
hand, until /grasp/lift_test or the next /grasp/reset.

Sim time stays monotonic across resets (a new episode starts one control period after the end
of the last), and in lockstep a reset's first frame goes out once every object-info reader has
acknowledged the new episode (or after INFO_ACK_WAIT_S, counted as object_info_unacked). The
lift test runs atomically (as fast as possible) and its end state is then published at its end
time. After the lift test the episode is finished: commands are ignored (the hand holds) until
the next /grasp/reset, and a lockstep simulator awaits no command (it re-publishes nothing;
/grasp/step still advances it).
"""

from __future__ import annotations

import ctypes
import gc
import json
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import rclpy
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, JointState, PointCloud2
from std_msgs.msg import String
from std_srvs.srv import Trigger

from grasp_msgs_py import actions, contract, frame_trace, hand, nodekit, qos, services, time_rule
from grasp_msgs_py import convert as cv
from grasp_msgs_py.executors import PoolExecutor
from grasp_msgs_py.nodekit import descriptor, relative
from grasp_sim_node import episode, lift, placement
from grasp_sim_node.period_timing import PeriodTiming
from grasp_sim_node.sim import GraspSim

NS = 1_000_000_000
# A reset waits this long (wall) for every object-info reader to acknowledge the new episode
# before its first frame goes out: a frame that overtook the info would be perceived with the
# last episode's object and filters, and the stack would part ways with the offline episode.
INFO_ACK_WAIT_S = 0.5


@dataclass
class _Command:
    action: np.ndarray  # (7,) normalised
    stamp_ns: int  # the cloud it answers
    received_ns: int  # sim time when it arrived


def _malloc_trim() -> None:
    """Return freed heap pages to the OS (glibc); a no-op elsewhere."""
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


class SimNode(Node):
    """Owns a GraspSim with one environment; see the module docstring for the interface."""

    def __init__(self, **kwargs) -> None:
        super().__init__("sim_node", **kwargs)
        p = self.declare_parameter
        p(
            "object",
            "cube",
            descriptor(
                "object of the first episode: a name known to grasp_sim_node.objects or a mesh path"
            ),
        )
        p(
            "seed",
            0,
            descriptor(
                "base seed: episode k without its own seed samples from default_rng([seed, k])"
            ),
        )
        p(
            "real_time_factor",
            1.0,
            descriptor(
                "sim seconds per wall second (0: as fast as possible); a cap in lockstep",
                read_only=False,
                lo=0.0,
                hi=1000.0,
            ),
        )
        p(
            "lockstep",
            False,
            descriptor(
                "advance one control period per /grasp/step call (or per answering command)"
            ),
        )
        p(
            "lockstep_on_command",
            False,
            descriptor(
                "with lockstep: a command answering the latest cloud also advances one period"
            ),
        )
        p(
            "lockstep_wait_s",
            0.1,
            descriptor(
                "lockstep: re-publish the latest frame when no command answers it within this "
                "(wall s)",
                read_only=False,
                lo=0.01,
                hi=3600.0,
            ),
        )
        p(
            "cloud_rate_hz",
            contract.CLOUD_RATE_HZ,
            descriptor(
                "camera cloud rate (sim Hz); clouds come at control-period ends, so at most "
                f"{contract.POLICY_RATE_HZ:g}",
                lo=0.1,
                hi=1000.0,
            ),
        )
        p(
            "joint_state_rate_hz",
            contract.JOINT_STATE_RATE_HZ,
            descriptor(
                "rate of /joint_states, poses and /clock (sim Hz), rounded to a divisor of the "
                "control period",
                lo=1.0,
                hi=500.0,
            ),
        )
        p(
            "command_timeout_s",
            time_rule.WATCHDOG_S,
            descriptor(
                "watchdog, both modes: the wrist stops and the fingers hold where their motors "
                "are when the command for the coming control period answers a cloud older than "
                "this, or none came (sim s; default 5 control periods; at least one cloud "
                "period + one control period is used)",
                read_only=False,
                lo=0.001,
                hi=3600.0,
            ),
        )
        p(
            "sim_cache_size",
            4,
            descriptor(
                "simulators (one per object) kept for reuse; the least recently used beyond "
                "this are freed (about 3 MB each)",
                lo=None,
            ),
        )
        p(
            "full_frame_clouds",
            False,
            descriptor(
                "cast every pixel (organised clouds) instead of only the object's image region "
                "(its points and the hand where it hides them); the object's points are "
                "identical either way"
            ),
        )
        p("stats_period_s", 2.0, descriptor("period of ~/stats (wall s)", lo=0.1, hi=3600.0))
        p(
            "log_throttle_s",
            2.0,
            descriptor(
                "the same kind of bad input is logged at most once per this (wall s)",
                read_only=False,
                lo=0.0,
                hi=3600.0,
            ),
        )
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        self.rtf = float(g("real_time_factor"))
        self.lockstep = bool(g("lockstep"))
        self.on_command = bool(g("lockstep_on_command"))
        self.lockstep_wait = float(g("lockstep_wait_s"))
        self._timeout_param = float(g("command_timeout_s"))
        self.command_timeout_ns = int(self._timeout_param * NS)  # set by _build_timing
        # lockstep: a period slower in wall time than the watchdog period in sim time stalls
        self.timing = PeriodTiming(self._timeout_param)
        self.cache_size = max(1, int(g("sim_cache_size")))
        self.full_frame = bool(g("full_frame_clouds"))
        self.base_seed = int(g("seed"))
        if self.on_command and not self.lockstep:
            self.get_logger().warning("lockstep_on_command has no effect without lockstep")
        self.drops = services.DropLog(self.get_logger().error, float(g("log_throttle_s")))
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._lock = threading.RLock()
        self._cond = threading.Condition(self._lock)
        self._running = True
        self._specs: dict = {}
        self._sims: OrderedDict[str, GraspSim] = OrderedDict()  # least recently used first
        self._build_lock = threading.Lock()  # one object build at a time, outside self._lock
        self.sim: GraspSim | None = None
        self.t_ns = 0
        self.ep: episode.Episode | None = None  # None until the first reset, in __init__
        self.ep_start_ns = 0  # the running episode's start (sim time)
        self.ep_length_ns: int | None = None  # its reset's interaction_s (None: unlimited)
        self._cmd: _Command | None = None
        self._finger_targets: np.ndarray | None = None
        self._state = "starting"
        self._last_cloud_ns = -1
        self._answered = False
        self._step_requests = 0
        self._steps_done = 0
        self._periods = 0
        self.counts = {
            "periods": 0,
            "clouds": 0,
            "commands": 0,
            "commands_applied": 0,
            "commands_stale_episode": 0,
            "commands_ignored_finished": 0,
            "watchdog_holds": 0,
            "hold_commands": 0,
            "commands_out_of_order": 0,
            "lockstep_republish": 0,
            "object_info_unacked": 0,
            "overruns": 0,
            "sims_built": 0,
            "sims_evicted": 0,
        }
        self.refused: dict[str, int] = {}  # service name -> refused requests
        self._rtf_window = (time.monotonic(), 0)

        t = qos.TOPIC_QOS
        self.pub_clock = self.create_publisher(ClockMsg, contract.CLOCK, t[contract.CLOCK])
        self.pub_js = self.create_publisher(
            JointState, relative(contract.JOINT_STATES), t[contract.JOINT_STATES]
        )
        self.pub_palm = self.create_publisher(
            cv.PoseStamped, relative(contract.PALM_POSE), t[contract.PALM_POSE]
        )
        self.pub_obj = self.create_publisher(
            cv.PoseStamped, relative(contract.OBJECT_POSE), t[contract.OBJECT_POSE]
        )
        self.pub_clouds = [
            self.create_publisher(PointCloud2, relative(n), t[n]) for n in contract.CAMERA_POINTS
        ]
        self.pub_info = [
            self.create_publisher(CameraInfo, relative(n), t[n]) for n in contract.CAMERA_INFO
        ]
        self.pub_object_info = self.create_publisher(
            String, relative(services.OBJECT_INFO), qos.LATCHED_QOS
        )
        self.pub_contact = self.create_publisher(
            String, relative(services.CONTACT_STATE), qos.STATE_QOS
        )
        self.create_subscription(
            JointState, relative(contract.COMMAND), self._on_command, t[contract.COMMAND]
        )
        # services in their own group: with the pool executor of main (PoolExecutor) a reset that
        # loads a mesh does not hold up commands, /grasp/step or the other services' refusals
        slow = MutuallyExclusiveCallbackGroup()
        for name, parse, handle, group in (
            (contract.SRV_RESET, services.parse_reset, self._reset_response, slow),
            (contract.SRV_DISTURB, services.parse_disturb, self._disturb, None),
            (contract.SRV_LIFT_TEST, services.parse_lift, self._lift, slow),
        ):
            self.create_service(
                SetParameters,
                relative(name),
                lambda rq, rs, n=name, p=parse, h=handle: self._serve(n, p, h, rq, rs),
                callback_group=group,
            )
        self.create_service(
            Trigger,
            relative(contract.SRV_STEP),
            self._srv_step,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self.trace = nodekit.frame_trace(self)
        self.stats = nodekit.Stats(self, self.drops, float(g("stats_period_s")), self._stats)
        nodekit.warn_undeclared(self)

        # the first episode, from the parameters (raises on a bad object: main exits 1)
        first = services.ResetRequest(object=str(g("object")))
        self._prepare_sim(first.object)
        with self._lock:
            self._reset(first)
        self._build_timing(float(g("cloud_rate_hz")), float(g("joint_state_rate_hz")))
        self._thread = threading.Thread(target=self._run, name="sim_loop", daemon=True)
        self._thread.start()
        self.context.on_shutdown(self.close)
        mode = (
            ("lockstep on commands" if self.on_command else "lockstep on /grasp/step")
            if self.lockstep
            else f"free-running at real_time_factor {self.rtf:g}"
        )
        self.get_logger().info(
            f"simulating {self.ep.info['object']['name']}: {mode}, clouds every "
            f"{self.cloud_every} control period(s), joint states at "
            f"{1.0 / (self.tick_sub * self.dt):g} Hz, "
            f"{'full-frame' if self.full_frame else 'ROI'} clouds"
        )

    # ------------------------------------------------------------------ set-up
    def _build_timing(self, cloud_rate: float, js_rate: float) -> None:
        n_sub, dt = self.ctrl_sub, self.dt
        want = max(1, round(1.0 / (js_rate * dt)))
        divisors = [d for d in range(1, n_sub + 1) if n_sub % d == 0]
        self.tick_sub = min(divisors, key=lambda d: abs(d - want))
        if abs(1.0 / (self.tick_sub * dt) - js_rate) > 1e-6:
            self.get_logger().warning(
                f"joint_state_rate_hz {js_rate:g} is not a divisor rate of the control period: "
                f"using {1.0 / (self.tick_sub * dt):g} Hz"
            )
        control_hz = 1.0 / (n_sub * dt)
        every = max(1, round(control_hz / cloud_rate))
        if self.lockstep and every != 1:
            self.get_logger().warning(
                f"lockstep: one cloud per control period (cloud_rate_hz {cloud_rate:g} ignored)"
            )
            every = 1
        elif abs(control_hz / every - cloud_rate) > 1e-6:
            self.get_logger().warning(
                f"cloud_rate_hz {cloud_rate:g}: clouds come at control-period ends, using "
                f"{control_hz / every:g} Hz"
            )
        self.cloud_every = every
        self._set_timeout(self._timeout_param)

    def _set_timeout(self, timeout_s: float) -> None:
        self._timeout_param = float(timeout_s)
        eff = time_rule.effective_command_timeout(timeout_s, self.cloud_every)
        if eff > timeout_s + 1e-9:
            self.get_logger().warning(
                f"command_timeout_s {timeout_s:g} is shorter than a cloud period plus a control "
                f"period: using {eff:g} s"
            )
        self.command_timeout_ns = int(round(eff * NS))
        self.timing.bound_s = eff

    def _on_set_parameters(self, params) -> SetParametersResult:
        for prm in params:
            if prm.name == "real_time_factor":
                self.rtf = float(prm.value)
            elif prm.name == "command_timeout_s":
                self._set_timeout(float(prm.value))
            elif prm.name == "lockstep_wait_s":
                self.lockstep_wait = float(prm.value)
            elif prm.name == "log_throttle_s":
                self.drops.period = float(prm.value)
        return SetParametersResult(successful=True)

    def _prepare_sim(self, name: str | None) -> None:
        """Build the simulator of object `name` if it is not cached: mesh loading and processing
        run here, *without* the simulator's lock, so the loop keeps its clock and topics while
        a new object is prepared (the reset then answers once it is ready). Raises on a bad
        object, before anything has changed."""
        name = name or self._object_name()
        with self._build_lock:
            with self._lock:
                if name in self._sims:
                    return
            spec, sim = self._build(name)
            with self._lock:
                self._specs[name] = spec
                self._sims[name] = sim

    def _build(self, name: str) -> tuple:
        from grasp_sim_node import objects

        spec = objects.load_object(name)
        sim = GraspSim([spec], n_envs=1)
        self.counts["sims_built"] += 1
        return spec, sim

    def _get_sim(self, name: str) -> GraspSim:
        """The simulator of object `name` (lock held): prepared by _prepare_sim (else built
        here, under the lock), marked most recently used."""
        if name not in self._sims:
            self._specs[name], self._sims[name] = self._build(name)
        self._sims.move_to_end(name)
        return self._sims[name]

    def _evict(self) -> None:
        """Free the least recently used simulators beyond `sim_cache_size` (never the running
        one). Called without the lock held: collecting them and handing the freed heap back
        to the OS (glibc malloc_trim; without it RSS creeps up as objects cycle) takes a few
        ms that the loop does not wait for."""
        with self._lock:
            victims = []
            while len(self._sims) > self.cache_size:
                old = [k for k, v in self._sims.items() if v is not self.sim]
                if not old:
                    break
                victims.append(self._sims.pop(old[0]))
                del self._specs[old[0]]
                self.counts["sims_evicted"] += 1
        if victims:
            del victims
            gc.collect()
            _malloc_trim()

    # ------------------------------------------------------------------ state changes
    def _set_state(self, state: str, why: str = "") -> None:
        if state != self._state:
            self._state = state
            text = f"state -> {state}" + (f": {why}" if why else "")
            # (one call site per severity: rclpy refuses a call site changing its severity)
            if state in ("stale", "waiting"):
                self.get_logger().warning(text)
            else:
                self.get_logger().info(text)

    # ------------------------------------------------------------------ the loop
    def _run(self) -> None:
        try:
            self._loop()
        except Exception as e:  # noqa: BLE001 - report, then let main exit non-zero
            if self._running and rclpy.ok(context=self.context):
                self.get_logger().fatal(f"simulation loop failed: {type(e).__name__}: {e}")
                self._failed = e
                rclpy.try_shutdown(context=self.context)

    def _loop(self) -> None:
        wall_next = time.monotonic()
        while self._running:
            with self._cond:
                if self.lockstep and not self._wait_for_trigger():
                    return
                episode = self.ep.index
                if self.lockstep:
                    timed = self.on_command and not self.ep.finished
                    self.timing.begin(time.monotonic(), episode if timed else None, self._ep_s())
                self._begin_period()
            if self.lockstep:
                wall_next = max(wall_next, time.monotonic())
            ticks = self.ctrl_sub // self.tick_sub
            for k in range(ticks):
                with self._cond:
                    if not self._running:
                        return
                    if self.ep.index != episode:  # a reset came in: start a fresh period
                        break
                    self.sim.step(self.tick_sub)
                    self.t_ns += self.tick_sub * self.dt_ns
                    last = k == ticks - 1
                    self._publish_tick()
                    if last:
                        self._end_period()
                wall_next = self._pace(wall_next)

    def _pace(self, wall_next: float) -> float:
        rtf = self.rtf
        if rtf <= 0.0:
            return time.monotonic()
        wall_next += self.tick_sub * self.dt / rtf
        delay = wall_next - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        elif delay < -0.1:  # far behind: do not try to catch up in a burst
            self.counts["overruns"] += 1
            wall_next = time.monotonic()
        return wall_next

    def _wait_for_trigger(self) -> bool:
        """Lockstep: block (lock held, released while waiting) until a /grasp/step request or,
        with lockstep_on_command, a command answering the latest cloud. False when stopping."""
        waited_since = time.monotonic()
        while self._running:
            if self._interaction_over():  # only the lift test or a reset moves on from here
                self._step_requests = 0
                self._set_state(
                    "interaction over",
                    f"t = {self._ep_s():.2f} s: waiting for {contract.SRV_LIFT_TEST} or "
                    f"{contract.SRV_RESET}",
                )
                self._cond.wait(timeout=self.lockstep_wait)
                continue
            if self._step_requests > 0:
                self._step_requests -= 1
                return True
            if self.ep.finished:  # the lift test ran: no command is awaited until a reset
                self._cond.wait(timeout=self.lockstep_wait)
                waited_since = time.monotonic()
                continue
            if self.on_command and self._answered:
                self.trace.mark(frame_trace.WAKE, self._last_cloud_ns)
                return True
            remaining = self.lockstep_wait - (time.monotonic() - waited_since)
            if remaining <= 0.0:
                if self.on_command:
                    self.counts["lockstep_republish"] += 1
                    if self.counts["commands"] == 0:  # start-up: the others are not up yet
                        self._set_state(
                            "waiting for the pipeline",
                            "no command yet: re-publishing the latest frame until one answers it",
                        )
                    else:
                        self._set_state(
                            "waiting",
                            "no command answers the latest cloud "
                            f"(t = {self.t_ns / NS:.3f} s): re-publishing it",
                        )
                    # the latched object info again too: a partner that joined while its
                    # first delivery was lost (a reader's history overrun) gets it this way
                    if self.ep.info is not None:
                        self.pub_object_info.publish(String(data=services.to_json(self.ep.info)))
                    self.trace.mark(frame_trace.REPUBLISH, self.t_ns)
                    self._publish_tick()
                    self._publish_clouds()
                waited_since = time.monotonic()
                continue
            self._cond.wait(timeout=remaining)
        return False

    def _begin_period(self) -> None:
        """Apply the newest command (or the watchdog's hold) for the coming control period."""
        self._answered = False
        if self.ep.finished:
            return
        if self._interaction_over():  # free-running: the hand holds, the clock runs on
            if self._state != "interaction over":
                f = self.sim.finger_setpoints()
                self.sim.set_command(np.zeros((1, 3)), f[None])
                self._finger_targets = f
                self._set_state(
                    "interaction over",
                    f"t = {self._ep_s():.2f} s: the hand holds until {contract.SRV_LIFT_TEST} or "
                    f"{contract.SRV_RESET}",
                )
            return
        cmd = self._cmd
        if cmd is None or cmd.stamp_ns < self.ep_start_ns:
            if self._finger_targets is None:  # nothing applied yet: the reset's hold stands
                if self._state not in ("running", "waiting for commands"):
                    self._set_state("waiting for commands")
                return
            age = self.t_ns - self.ep_start_ns
        else:
            age = self.t_ns - cmd.stamp_ns  # by the answered cloud's stamp, in both modes
        if cmd is None or age > self.command_timeout_ns:
            # the watchdog: no command answers a cloud of the last command_timeout_s
            self.counts["watchdog_holds"] += 1
            self._set_state(
                "stale",
                f"no command for the clouds of the last {age / NS:.2f} s of sim time: wrist "
                "stopped, fingers held where they are",
            )
            f = self.sim.finger_setpoints()
            self.sim.set_command(np.zeros((1, 3)), f[None])
            self._finger_targets = f
            self._cmd = None
            return
        v, f = actions.to_physical(cmd.action)
        self.sim.set_command(v[None], f[None])
        self._finger_targets = f
        self.counts["commands_applied"] += 1
        self._set_state("running")

    def _end_period(self) -> None:
        self._periods += 1
        self.counts["periods"] += 1
        self._fire_if_due()
        self._update_contacts()
        if self._periods % self.cloud_every == 0:
            self._publish_clouds()
        self._steps_done += 1
        self.timing.end(time.monotonic())
        self._cond.notify_all()

    # ------------------------------------------------------------------ publishing
    def _publish_tick(self) -> None:
        sim, stamp = self.sim, cv.stamp_from_ns(self.t_ns)
        self.pub_clock.publish(ClockMsg(clock=stamp))
        self.pub_js.publish(cv.joint_state_to_msg(hand.ALL_JOINTS, *sim.joint_state(), stamp))
        _, pos = sim.palm_pose()
        quat = hand.yaw_quat(sim.wrist_q()[0, 3])
        self.pub_palm.publish(cv.pose_to_msg(pos[0], quat, contract.WORLD_FRAME, stamp))
        opos, oquat = sim.object_pose()
        if np.isfinite(opos).all() and np.isfinite(oquat).all():
            q = oquat[0] / np.linalg.norm(oquat[0])
            self.pub_obj.publish(cv.pose_to_msg(opos[0], q, contract.WORLD_FRAME, stamp))

    def _publish_clouds(self) -> None:
        sim, stamp = self.sim, cv.stamp_from_ns(self.t_ns)
        clouds = sim.cast(roi=not self.full_frame)
        self.trace.mark(frame_trace.FRAME, self.t_ns)  # the clouds are cast: out they go
        for ci, cam in enumerate(sim.rig.cameras):
            sel = clouds.camera[0] == ci
            if self.full_frame:  # organised: all pixels in row-major order, NaN where no hit
                xyz = clouds.xyz[0, sel].astype(np.float32)
                xyz[~clouds.mask[0, sel]] = np.nan
                xyz = xyz.reshape(cam.height, cam.width, 3)
                rgb = clouds.rgb[0, sel].reshape(cam.height, cam.width, 3)
            else:  # unorganised: the object's points and the hand where it hides them
                keep = sel & clouds.mask[0]
                xyz, rgb = clouds.xyz[0, keep], clouds.rgb[0, keep]
            self.pub_clouds[ci].publish(cv.cloud_to_msg(xyz, rgb, contract.WORLD_FRAME, stamp))
            self.pub_info[ci].publish(
                cv.camera_info_to_msg(
                    cam.width,
                    cam.height,
                    cam.fx,
                    cam.fy,
                    cam.cx,
                    cam.cy,
                    contract.CAMERA_FRAMES[ci],
                    stamp,
                )
            )
        self._last_cloud_ns = self.t_ns
        self.counts["clouds"] += 1

    def _update_contacts(self, track: bool = True) -> None:
        """The period's grasp tracking (episode.Episode; track false: only the contact state,
        at a reset or after the lift test) and its /grasp/contact_state."""
        t = self._ep_s()
        if track:
            doc, log = self.ep.update(t)
            for severity, text in log:  # one call site per severity (rclpy's rule)
                if severity == "warning":
                    self.get_logger().warning(text)
                else:
                    self.get_logger().info(text)
        else:
            doc = self.ep.contact_state(t)
        doc = {"stamp": self.t_ns / NS, **doc, "state": self._state}
        self.pub_contact.publish(String(data=services.to_json(doc)))

    def _ep_s(self) -> float:
        return (self.t_ns - self.ep_start_ns) / NS

    def _interaction_over(self) -> bool:
        """The reset's interaction_s has run (and the lift test has not yet)."""
        end = self.ep_length_ns
        return end is not None and not self.ep.finished and self.t_ns - self.ep_start_ns >= end

    def _object_name(self) -> str:
        """The running episode's object (the default of a reset without one)."""
        return self.ep.info["object"]["name"] if self.ep is not None else "cube"

    def _stats(self) -> tuple[dict, bool, dict]:
        now = time.monotonic()
        t0, s0 = self._rtf_window
        rtf = (self.t_ns - s0) / NS / max(now - t0, 1e-9)
        self._rtf_window = (now, self.t_ns)
        doc = {
            "node": self.get_name(),
            "state": self._state,
            "episode": self.ep.index,
            "sim_time": self.t_ns / NS,
            "real_time_factor": rtf,
            **self.counts,
            "dropped": dict(self.drops.counts),
            "refused": dict(self.refused),
        }
        with self._cond:  # the loop thread writes it
            timing = self.timing.as_dict()
        recent = timing.pop("slow_recent")
        doc.update(timing, slow_recent=recent)
        degraded = self._state.startswith(("waiting", "stale"))
        return (
            doc,
            degraded,
            {k: v for k, v in doc.items() if k not in ("node", "state", "slow_recent")},
        )

    # ------------------------------------------------------------------ command input
    def _on_command(self, msg: JointState) -> None:
        try:
            action, stamp = cv.msg_to_command(msg)
        except (ValueError, TypeError) as e:
            self.drops.drop("bad_command", f"dropped a command on {contract.COMMAND}: {e}")
            return
        ns = cv.stamp_to_ns(stamp)
        if msg.header.frame_id == contract.HOLD_FRAME:
            # the policy holding (no observation): it answers no cloud, so it never advances a
            # lockstep period; the watchdog holds the wrist once the last answer is too old
            with self._cond:
                self.counts["hold_commands"] += 1
            return
        self.trace.mark(frame_trace.CMD_IN, ns)
        with self._cond:
            self.counts["commands"] += 1
            if ns < self.ep_start_ns:
                self.counts["commands_stale_episode"] += 1  # answers a cloud of the last episode
                return
            if self.ep.finished:  # the lift test ran: the hand holds until the next reset
                self.counts["commands_ignored_finished"] += 1
                return
            why = time_rule.command_age_ok(ns, self.t_ns, self.command_timeout_ns)
            if why is not None:
                self.drops.drop(
                    "future_command" if why == time_rule.FUTURE else "stale_command",
                    f"dropped a command stamped {ns / NS:.3f} s: "
                    + (
                        f"no cloud that late was published (sim time {self.t_ns / NS:.3f} s)"
                        if why == time_rule.FUTURE
                        else f"older than command_timeout_s ({self.command_timeout_ns / NS:g} s) "
                        f"at sim time {self.t_ns / NS:.3f} s"
                    ),
                )
                return
            if self._cmd is not None and ns < self._cmd.stamp_ns:
                # answers an older cloud than the command already here: commands only go
                # forward (a repeated or reordered answer never replaces the newest one)
                self.counts["commands_out_of_order"] += 1
                return
            self._cmd = _Command(action, ns, self.t_ns)
            if ns == self._last_cloud_ns:
                self._answered = True
                if self._state.startswith("waiting"):
                    self._set_state("running")
                self._cond.notify_all()

    # ------------------------------------------------------------------ services
    def _serve(self, name: str, parse, handle, request, response):
        """Parse a typed-argument request and run its handler. A refused or failing request
        gets successful=false with the reason (and changes nothing); the node never crashes."""
        try:
            req = parse(services.args_from_parameters(request.parameters))
            return handle(req, response)
        except services.RequestError as e:
            self._refuse(name)
            self.get_logger().error(f"{name} refused: {e}")
            return services.fill_response(response, False, str(e))
        except Exception as e:  # noqa: BLE001 - e.g. an object that fails to load
            self._refuse(name)
            self.get_logger().error(f"{name} failed: {type(e).__name__}: {e}")
            return services.fill_response(response, False, f"{type(e).__name__}: {e}")

    def _refuse(self, name: str) -> None:
        with self._lock:
            self.refused[name] = self.refused.get(name, 0) + 1

    def _reset_response(self, req: services.ResetRequest, response):
        self._prepare_sim(req.object)  # mesh work off the loop's lock: it keeps publishing
        with self._cond:
            info = self._reset(req)
        self._evict()
        return services.fill_response(response, True, info)

    def _reset(self, req: services.ResetRequest) -> dict:
        """Start episode k + 1 (lock held). Validates everything before changing anything."""
        name = req.object or self._object_name()
        sim = self._get_sim(name)  # may raise: nothing has changed yet
        spec = self._specs[name]
        index = self.ep.index + 1 if self.ep is not None else 1
        seed = req.seed if req.seed is not None else [self.base_seed, index]
        if req.initial_state == services.NORMAL and req.x is not None:
            why = services.clear_of_hand(
                req.x,
                req.y,
                placement.footprint_radius(spec),
                placement.HAND_FOOTPRINT,
                placement.MIN_DISTANCE,
            )
            if why:
                raise services.RequestError(why)
        rng = np.random.default_rng(seed)
        start = episode.draw_start(rng, spec, req.initial_state, req.motion)
        if req.initial_state == services.NORMAL:
            start = episode.with_request(start, req.x, req.y, req.yaw, req.velocity)
        self.sim = sim
        filter_start = episode.apply_start(sim, 0, 0, start)
        self.dt = float(sim.dt)
        self.dt_ns = int(round(self.dt * NS))
        self.ctrl_sub = sim.cfg.n_substeps
        # sim time stays monotonic: the new episode starts one period after the last frame (a
        # key start's closing motion is part of the reset, like the offline environment's)
        if self.ep is not None:
            self.t_ns += self.ctrl_sub * self.dt_ns
            if self.ep.armed is not None:
                self.get_logger().info(
                    f"the reset discards the armed push {self.ep.armed.as_dict()}"
                )
        armed = req.armed_push()
        info = {
            "episode": index,
            "reset_stamp": self.t_ns / NS,
            "reset_ns": self.t_ns,
            "object": episode.object_description(spec),
            "initial_state": req.initial_state,
            "motion": req.motion,
            **start.as_dict(),
            "seed": seed,
            "filter_start": filter_start.tolist(),
            "interaction_s": req.interaction_s,
            "push": req.push,
            "push_within": None if armed is None else armed.within,
        }
        self.ep = episode.Episode(sim, index, start, info)
        self.ep.armed = armed  # before any period runs (lockstep or not)
        # the interaction's length on the control-period grid (lockstep stops exactly there)
        self.ep_length_ns = (
            None
            if req.interaction_s is None
            else int(round(req.interaction_s * NS / (self.ctrl_sub * self.dt_ns)))
            * self.ctrl_sub
            * self.dt_ns
        )
        self.ep_start_ns = self.t_ns
        self.timing.stop()  # the period a reset broke off is not timed
        self._cmd = None
        self._finger_targets = None
        self._periods = 0
        self.pub_object_info.publish(String(data=services.to_json(info)))
        # lockstep only: a free-running clock must not stand still for a reader that is gone
        if self.lockstep and not self.pub_object_info.wait_for_all_acked(
            Duration(seconds=INFO_ACK_WAIT_S)
        ):
            self.counts["object_info_unacked"] += 1  # a reader gone or stalled: go on
        self._publish_tick()
        self._update_contacts(track=False)
        self._publish_clouds()
        self._answered = False
        self._set_state("waiting for commands")
        v = start.velocity
        self.get_logger().info(
            f"episode {index}: {spec.name} at ({info['x']:.3f}, {info['y']:.3f}) yaw "
            f"{info['yaw']:.2f}, {req.initial_state}, {req.motion}"
            + (f" at {np.linalg.norm(v):.2f} m/s" if v is not None else "")
        )
        self._cond.notify_all()
        return info

    def _disturb(self, req: services.DisturbRequest, response):
        with self._cond:
            ep = self.ep
            if req.within is None:
                out = ep.disturb(req, self._ep_s(), stamp=self.t_ns / NS)
                self.get_logger().info(f"disturbance at t = {out['t']:.2f} s: {req.as_dict()}")
                return services.fill_response(response, True, out)
            why = ep.refuse_arm()
            if why is not None:
                self._refuse(contract.SRV_DISTURB)
                self.get_logger().error(f"/grasp/disturb refused: {why}")
                return services.fill_response(response, False, why)
            ep.armed = req
            out = {
                **req.as_dict(),
                "armed": True,
                "episode": ep.index,
                "stamp": self.t_ns / NS,
                "t": self._ep_s(),
            }
        self.get_logger().info(
            f"push armed at t = {out['t']:.2f} s: fires once the hand is within "
            f"{req.within * 100:.1f} cm of the object"
            + (f" or at t = {req.latest:.2f} s" if req.latest is not None else "")
        )
        return services.fill_response(response, True, out)

    def _fire_if_due(self) -> None:
        """An armed push fires at the end of the first period within its distance (lock held)."""
        out = self.ep.fire_if_due(self._ep_s(), stamp=self.t_ns / NS)
        if out is not None:
            self.get_logger().info(
                f"armed push fired at t = {out['t']:.2f} s, hand-object distance "
                f"{out['distance'] * 100:.1f} cm: {out['vector']} m/s (world)"
            )

    def _lift(self, req: services.LiftRequest, response):
        with self._cond:
            ep = self.ep
            if ep.finished:
                why = (
                    f"the lift test already ran in episode {ep.index}; call "
                    f"{contract.SRV_RESET} first"
                )
                self._refuse(contract.SRV_LIFT_TEST)
                self.get_logger().error(f"/grasp/lift_test refused: {why}")
                return services.fill_response(response, False, why)
            if ep.armed is not None:
                self.get_logger().warning(
                    f"the lift test discards the armed push {ep.armed.as_dict()}"
                )
            interaction = self._ep_s()
            self._set_state("lift test", f"{req.test} at t = {interaction:.2f} s")
            wall = time.monotonic()
            out = ep.lift_test(req.test, req.seed, interaction)
            out["wall_s"] = time.monotonic() - wall
            self.t_ns += int(round(lift.DURATION * NS))
            self._publish_tick()
            self._update_contacts(track=False)
            self._publish_clouds()
            self._set_state(
                "finished",
                f"lift test {'passed' if out['success'] else 'failed'} "
                f"({out['reason']}); commands are ignored until {contract.SRV_RESET}",
            )
            self._cond.notify_all()
        return services.fill_response(response, True, out)

    def _srv_step(self, request, response):
        if not self.lockstep:
            self._refuse(contract.SRV_STEP)
            response.success = False
            response.message = "lockstep is off: the simulator runs freely (set lockstep:=true)"
            return response
        with self._cond:
            if self._interaction_over():
                self._refuse(contract.SRV_STEP)
                response.success = False
                response.message = (
                    f"the interaction ended at t = {self._ep_s():.2f} s (the reset's "
                    f"interaction_s): call {contract.SRV_LIFT_TEST} or {contract.SRV_RESET}"
                )
                return response
            target = self._steps_done + 1
            self._step_requests += 1
            self._cond.notify_all()
            deadline = time.monotonic() + 30.0
            while self._steps_done < target and self._running:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._cond.wait(timeout=left)
            ok = self._steps_done >= target
            response.success = ok
            response.message = (
                json.dumps({"stamp": self.t_ns / NS, "t": self._ep_s(), "episode": self.ep.index})
                if ok
                else "step timed out"
            )
        return response

    # ------------------------------------------------------------------ shutdown
    def close(self) -> None:
        with self._cond:
            self._running = False
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)


def main(args: list[str] | None = None) -> int:
    # two threads: a reset preparing a new object (its own callback group) does not hold up
    # commands and the other services
    return nodekit.run(
        SimNode,
        "sim_node",
        args,
        __doc__,
        "src/grasp_sim_node/config/sim_node.yaml",
        executor=lambda: PoolExecutor(num_threads=2),
    )


if __name__ == "__main__":
    raise SystemExit(main())
