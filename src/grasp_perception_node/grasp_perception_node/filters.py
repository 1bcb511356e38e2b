"""First-order low-pass filters for the proprioception (paper III-B: filtered before the policy).

`LowPass` is the exact discretisation of a first-order lag with time constant 1/(2 pi fc) fed
with a sample-and-hold input at rate fs: y += alpha * (x - y), alpha = 1 - exp(-2 pi fc / fs),
so its step response after n samples is 1 - exp(-2 pi fc n / fs), as the continuous filter's.
"""

from __future__ import annotations

import math

import numpy as np

from grasp_msgs_py import contract

DEFAULT_RATE_HZ = contract.POLICY_RATE_HZ  # policy / observation rate the defaults below suit
# Cut-offs (Hz) at DEFAULT_RATE_HZ. The paper gives no numbers; it filters proprioception only
# to remove jitter, and its encoders are clean (IV-F). 10 Hz sits just below the 12.5 Hz
# Nyquist limit: it damps sample-to-sample chatter of contact torques while lagging by only
# 1/(2 pi 10) = 16 ms, under half a 40 ms step (alpha = 0.92), so the policy still sees contact
# onsets within the step they happen.
DEFAULT_CUTOFFS: dict[str, float] = {"q": 10.0, "tau": 10.0}


def lowpass_alpha(cutoff_hz: float, rate_hz: float) -> float:
    """Smoothing factor 1 - exp(-2 pi fc / fs) (1 = no filtering)."""
    if cutoff_hz <= 0.0 or rate_hz <= 0.0:
        raise ValueError("cut-off and rate must be > 0")
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz / rate_hz)


class LowPass:
    """Batched first-order low-pass filter; axis 0 of `shape` indexes environments.

    An environment's first sample after construction passes through unfiltered (the state
    starts there) unless `reset` set its state first.
    """

    def __init__(self, cutoff_hz: float, rate_hz: float, shape: tuple[int, ...]) -> None:
        self.alpha = lowpass_alpha(cutoff_hz, rate_hz)
        self.state = np.zeros(shape)
        self._primed = np.zeros(shape[0], bool)

    def reset(self, value: np.ndarray | float, mask: np.ndarray | None = None) -> None:
        """Set the state of all environments, or of those where the boolean mask (E,) is true.

        `value` broadcasts to the selected rows (in environment order).
        """
        sel = slice(None) if mask is None else np.asarray(mask, bool)
        self.state[sel] = value
        self._primed[sel] = True

    def __call__(self, x: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """Filter one sample (shape, or the given rows only) and return the new output (a copy)."""
        sel = slice(None) if rows is None else np.asarray(rows, np.int64)
        state = self.state[sel]
        x = np.broadcast_to(np.asarray(x, dtype=float), state.shape)
        primed = self._primed[sel]
        state = np.where(primed.reshape((-1,) + (1,) * (state.ndim - 1)), state, x)
        state = state + self.alpha * (x - state)
        self.state[sel] = state
        self._primed[sel] = True
        return state.copy()
