"""One perception step: cameras' clouds + proprioception -> the state S = {P, q, theta, tau, d, V}.

The same batched code serves the ROS node (E = 1) and the vectorised RL environment (E envs),
and it returns, next to the observation vector, the intermediate products the reward needs
(dense cloud, key points, nearest points), so they are computed once per step.

Order (paper III-B, III-D, IV-F): Eq. 7 noise on the raw merged cloud (if sigma > 0) ->
colour segmentation -> dense cloud -> key points -> nearest points d, V (dense cloud) ->
down-sampling to 32 points P -> palm frame -> low-pass filtered q, tau -> `obs_layout` vector.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from grasp_msgs_py import hand, obs_layout

from .distances import D_MAX, nearest_points
from .downsample import downsample
from .filters import DEFAULT_CUTOFFS, DEFAULT_RATE_HZ, LowPass
from .keypoints import hand_state_world, points_to_palm, vectors_to_palm, wrap_angle
from .noise import add_noise
from .segmentation import COLOR_TOL, segment

N_Q = len(hand.FINGER_JOINTS)
N_TAU = len(hand.FINGER_MOTORS)


@dataclass
class PerceptionResult:
    """Batched products of one step (E environments; world frame unless named palm)."""

    obs: np.ndarray  # (E, obs_layout.SIZE) the state vector, laid out by obs_layout.SLICES
    dense: np.ndarray  # (E, K, 3) segmented object points (after noise); use dense_mask
    dense_mask: np.ndarray  # (E, K) real points of `dense`
    n_dense: np.ndarray  # (E,) object points seen
    palm_rot: np.ndarray  # (E, 3, 3) world-from-palm rotation
    palm_pos: np.ndarray  # (E, 3) palm centre
    keypoints: np.ndarray  # (E, 16, 3) hand key points
    normals: np.ndarray  # (E, 16, 3) their unit surface normals
    nearest: np.ndarray  # (E, 16, 3) nearest dense object point per key point (kp if none)
    d: np.ndarray  # (E, 16) distances key point -> nearest point (D_MAX if no point)
    v: np.ndarray  # (E, 16, 3) unit vectors key point -> nearest point (0 if no point)
    v_palm: np.ndarray  # (E, 16, 3) the same in the palm frame (as in obs)
    points: np.ndarray  # (E, 32, 3) P, down-sampled object points
    points_palm: np.ndarray  # (E, 32, 3) P in the palm frame (as in obs; zeros if no point)
    n_valid: np.ndarray  # (E,) real points in P (the rest repeat P[:, 0])
    q: np.ndarray  # (E, 8) filtered finger joint angles
    tau: np.ndarray  # (E, 4) filtered normalised finger torques
    theta: np.ndarray  # (E,) wrapped wrist yaw


def assemble(
    points_palm: np.ndarray,
    q: np.ndarray,
    theta: np.ndarray,
    tau: np.ndarray,
    d: np.ndarray,
    v_palm: np.ndarray,
    valid: np.ndarray,
) -> np.ndarray:
    """The (E, obs_layout.SIZE) vector, every field written through obs_layout.SLICES."""
    n_env = len(q)
    fields = {
        "P": points_palm,
        "q": q,
        "theta": theta,
        "tau": tau,
        "d": d,
        "V": v_palm,
        "valid": valid,
    }
    obs = np.empty((n_env, obs_layout.SIZE))
    for f in obs_layout.FIELDS:
        obs[:, obs_layout.SLICES[f.name]] = np.reshape(fields[f.name], (n_env, f.size))
    return obs


class Perception:
    """Stateful (filters, noise stream) perception of E environments.

    obj_rgb: uint8 object colour, (3,) for all or (E, 3) per environment (`segmentation.rgb8`
    converts an `ObjectSpec.rgba`). noise_sigma: Eq. 7 sigma in metres, 0 = off (training);
    needs a seeded `rng`. cutoffs: low-pass cut-offs (Hz) for "q" and "tau" at `rate_hz`.
    """

    def __init__(
        self,
        n_envs: int,
        obj_rgb: np.ndarray,
        *,
        noise_sigma: float = 0.0,
        rng: np.random.Generator | None = None,
        rate_hz: float = DEFAULT_RATE_HZ,
        cutoffs: Mapping[str, float] | None = None,
        color_tol: int = COLOR_TOL,
        d_max: float = D_MAX,
    ) -> None:
        if noise_sigma > 0.0 and rng is None:
            raise ValueError("noise_sigma > 0 needs a seeded numpy Generator `rng`")
        self.n_envs = n_envs
        self.obj_rgb = np.zeros((n_envs, 3), np.uint8)
        self.set_object_color(obj_rgb)
        self.noise_sigma = float(noise_sigma)
        self.rng = rng
        self.color_tol = color_tol
        self.d_max = d_max
        cut = {**DEFAULT_CUTOFFS, **(cutoffs or {})}
        self.q_filter = LowPass(cut["q"], rate_hz, (n_envs, N_Q))
        self.tau_filter = LowPass(cut["tau"], rate_hz, (n_envs, N_TAU))

    def set_object_color(self, obj_rgb: np.ndarray, env_ids: np.ndarray | None = None) -> None:
        """Object colour (3,) or (len(env_ids), 3) for all or the given environments."""
        sel = slice(None) if env_ids is None else np.asarray(env_ids)
        self.obj_rgb[sel] = np.asarray(obj_rgb, dtype=np.uint8)

    def reset(self, env_ids: np.ndarray | list[int], q0: np.ndarray, tau0: np.ndarray) -> None:
        """Restart the filters of `env_ids` at q0 (n, 8) and tau0 (n, 4), rows in env_ids order
        (or (8,) / (4,) for all of them)."""
        ids = np.asarray(env_ids, dtype=np.int64).reshape(-1)
        ids, first = np.unique(ids, return_index=True)  # sorted, as a mask selects rows
        mask = np.zeros(self.n_envs, bool)
        mask[ids] = True
        for filt, value, width in ((self.q_filter, q0, N_Q), (self.tau_filter, tau0, N_TAU)):
            value = np.asarray(value, dtype=float)
            rows = value.reshape(-1, width)[first] if value.ndim == 2 else value
            filt.reset(rows, mask)

    def process(
        self,
        clouds_xyz: np.ndarray,
        clouds_rgb: np.ndarray,
        mask: np.ndarray | None,
        q: np.ndarray,
        wrist: np.ndarray,
        tau_normalised: np.ndarray,
        obj_rgb: np.ndarray | None = None,
        env_ids: np.ndarray | None = None,
    ) -> PerceptionResult:
        """Perceive one step of all environments.

        clouds_xyz (E, M, 3) float world frame and clouds_rgb (E, M, 3) uint8 are both cameras'
        clouds concatenated (`segmentation.merge_clouds`), mask (E, M) their real points (None:
        all); q (E, 8) finger joints, wrist (E, 4) = x, y, z, yaw joints, tau_normalised (E, 4)
        finger motor torques / hand.TAU_MAX; obj_rgb overrides the configured colours.
        env_ids: the inputs are these environments only (their filters alone advance).
        For one frame pass E = 1 (unbatched (M, 3) / (8,) ... inputs are promoted to E = 1).
        """
        xyz = np.asarray(clouds_xyz, dtype=float)
        if xyz.ndim == 2:  # single frame
            xyz, clouds_rgb = xyz[None], np.asarray(clouds_rgb)[None]
            mask = None if mask is None else np.asarray(mask)[None]
        n_env = len(xyz)
        rows = None if env_ids is None else np.asarray(env_ids, np.int64).reshape(-1)
        expected = self.n_envs if rows is None else len(rows)
        if n_env != expected:
            raise ValueError(f"got {n_env} environments, expected {expected}")
        q = np.asarray(q, dtype=float).reshape(n_env, N_Q)
        wrist = np.asarray(wrist, dtype=float).reshape(n_env, 4)
        tau = np.asarray(tau_normalised, dtype=float).reshape(n_env, N_TAU)
        colour = (
            obj_rgb
            if obj_rgb is not None
            else (self.obj_rgb if rows is None else self.obj_rgb[rows])
        )

        if self.noise_sigma > 0.0:
            xyz = add_noise(xyz, self.noise_sigma, self.rng)
        dense, dense_mask, n_dense = segment(xyz, clouds_rgb, mask, colour, self.color_tol)

        kp, kn, rot, pos = hand_state_world(q, wrist)
        near = nearest_points(kp, dense, dense_mask, self.d_max)
        v_palm = vectors_to_palm(near.v, rot)

        ds = downsample(dense, dense_mask)
        p_palm = points_to_palm(ds.points, rot, pos)
        p_palm[ds.n_valid == 0] = 0.0

        q_f = self.q_filter(q, rows)
        tau_f = self.tau_filter(tau, rows)
        theta = wrap_angle(wrist[:, 3])
        valid = ds.n_valid / obs_layout.N_POINTS
        obs = assemble(p_palm, q_f, theta, tau_f, near.d, v_palm, valid)
        return PerceptionResult(
            obs=obs,
            dense=dense,
            dense_mask=dense_mask,
            n_dense=n_dense,
            palm_rot=rot,
            palm_pos=pos,
            keypoints=kp,
            normals=kn,
            nearest=near.points,
            d=near.d,
            v=near.v,
            v_palm=v_palm,
            points=ds.points,
            points_palm=p_palm,
            n_valid=ds.n_valid,
            q=q_f,
            tau=tau_f,
            theta=theta,
        )
