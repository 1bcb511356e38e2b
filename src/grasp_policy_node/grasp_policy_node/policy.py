"""Inference of the trained policy: torch + numpy only (no training library).

A model directory holds `policy.safetensors` (the actor's layers and the observation
normaliser's statistics; tensors only, nothing that can run code) and `policy.json`, the model
card (config, observation-layout version, steps, wall time, git commit, evaluation results).
Loading checks the card's fields (types and ranges), the layout version, every tensor's shape
and finiteness and the variance's sign, and fails with one line naming the file on any mismatch
or corruption (PolicyLoadError).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from grasp_msgs_py import actions, obs_layout

WEIGHTS = "policy.safetensors"
CARD = "policy.json"


class PolicyLoadError(RuntimeError):
    pass


ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}


def build_actor(
    obs_size: int, hidden: list[int], act_size: int, activation: str
) -> torch.nn.Sequential:
    """The paper's actor: a fully connected network with two hidden layers (Fig. 2)."""
    act = ACTIVATIONS[activation]
    layers: list[torch.nn.Module] = []
    size = obs_size
    for h in hidden:
        layers += [torch.nn.Linear(size, h), act()]
        size = h
    layers.append(torch.nn.Linear(size, act_size))
    return torch.nn.Sequential(*layers)


def weights_sha256(model_dir: str | Path) -> str | None:
    """The hex SHA-256 of a model's weights file (None if it has none): what names a trained
    policy in stored results, wherever its folder lies."""
    path = Path(model_dir) / WEIGHTS
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None


def read_card(model_dir: str | Path) -> dict:
    path = Path(model_dir) / CARD
    try:
        card = json.loads(path.read_text())
    except FileNotFoundError as e:
        raise PolicyLoadError(f"{path}: model card not found") from e
    except IsADirectoryError as e:
        raise PolicyLoadError(f"{path}: is a directory, not a model card") from e
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise PolicyLoadError(f"{path}: not a valid JSON model card ({e})") from e
    except OSError as e:
        raise PolicyLoadError(f"{path}: cannot read the model card ({e})") from e
    if not isinstance(card, dict):
        raise PolicyLoadError(
            f"{path}: the model card must be a JSON object, got {type(card).__name__}"
        )
    return card


def _is_number(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def card_fields(card: dict, path: Path) -> tuple[list[int], str, float, float]:
    """(hidden sizes, activation, clip_obs, epsilon) from the card, every field's type and range
    checked; a PolicyLoadError naming the card and the field otherwise."""

    def bad(field: str, want: str, got: object) -> PolicyLoadError:
        return PolicyLoadError(f"{path}: field {field} must be {want}, got {got!r}")

    arch = card.get("actor", {})
    if not isinstance(arch, dict):
        raise bad("actor", "an object", arch)
    hidden = arch.get("hidden", [256, 256])
    if not isinstance(hidden, list) or not all(
        isinstance(h, int) and not isinstance(h, bool) and 0 < h <= 65536 for h in hidden
    ):
        raise bad("actor.hidden", "a list of layer sizes (ints in [1, 65536])", hidden)
    activation = arch.get("activation", "tanh")
    if activation not in ACTIVATIONS:
        raise bad("actor.activation", f"one of {', '.join(ACTIVATIONS)}", activation)
    norm = card.get("normalize", {})
    if not isinstance(norm, dict):
        raise bad("normalize", "an object", norm)
    clip_obs = norm.get("clip_obs", 10.0)
    if not _is_number(clip_obs) or not (0.0 < float(clip_obs) < float("inf")):
        raise bad("normalize.clip_obs", "a finite number > 0", clip_obs)
    epsilon = norm.get("epsilon", 1e-8)
    if not _is_number(epsilon) or not (0.0 <= float(epsilon) < float("inf")):
        raise bad("normalize.epsilon", "a finite number >= 0", epsilon)
    return list(hidden), str(activation), float(clip_obs), float(epsilon)


class LearnedPolicy:
    """obs (E, SIZE) -> deterministic normalised actions (E, 7), as the policy node needs.

    Loading validates everything before the first observation: the card's field types, the
    layout version, every tensor's presence, shape and finiteness, the variance's sign; any
    failure is one PolicyLoadError line naming the file."""

    def __init__(self, model_dir: str | Path):
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        model_dir = Path(model_dir)
        card_path = model_dir / CARD
        self.card = read_card(model_dir)
        version = self.card.get("obs_layout_version")
        if version != obs_layout.VERSION:
            raise PolicyLoadError(
                f"{card_path}: observation layout {version!r} does not match this code's "
                f"{obs_layout.VERSION!r}; retrain or check out the matching version"
            )
        hidden, activation, self.clip_obs, self.epsilon = card_fields(self.card, card_path)
        path = model_dir / WEIGHTS
        try:
            tensors = load_file(str(path))
        except FileNotFoundError as e:
            raise PolicyLoadError(f"{path}: weights not found") from e
        except (SafetensorError, OSError, ValueError, RuntimeError) as e:
            raise PolicyLoadError(f"{path}: corrupt weights file ({e})") from e
        for name, t in tensors.items():
            if not t.is_floating_point():
                raise PolicyLoadError(f"{path}: tensor {name} has dtype {t.dtype}, not a float")
            if not bool(torch.isfinite(t).all()):
                n = int((~torch.isfinite(t)).sum())
                raise PolicyLoadError(f"{path}: tensor {name} has {n} non-finite value(s)")
        self.actor = build_actor(obs_layout.SIZE, hidden, actions.ACTION_SIZE, activation)
        want = {k: tuple(v.shape) for k, v in self.actor.state_dict().items()}
        state = {k[len("actor.") :]: v for k, v in tensors.items() if k.startswith("actor.")}
        missing = sorted(set(want) - set(state))
        extra = sorted(set(state) - set(want))
        if missing or extra:
            raise PolicyLoadError(
                f"{path}: weights do not fit the card's actor (hidden {hidden}): missing "
                f"{['actor.' + k for k in missing]}, unexpected {['actor.' + k for k in extra]}"
            )
        for k, shape in want.items():
            if tuple(state[k].shape) != shape:
                raise PolicyLoadError(
                    f"{path}: tensor actor.{k} has shape {tuple(state[k].shape)}, the card's "
                    f"actor (hidden {hidden}) needs {shape}"
                )
        self.actor.load_state_dict({k: v.float() for k, v in state.items()}, strict=True)
        stats = {}
        for key in ("obs_rms.mean", "obs_rms.var"):
            if key not in tensors:
                raise PolicyLoadError(f"{path}: missing normaliser statistics {key!r}")
            stats[key] = tensors[key].double().numpy()
            if stats[key].shape != (obs_layout.SIZE,):
                raise PolicyLoadError(
                    f"{path}: tensor {key} has shape {stats[key].shape}, expected "
                    f"({obs_layout.SIZE},) (the observation layout {obs_layout.VERSION})"
                )
        self.obs_mean, self.obs_var = stats["obs_rms.mean"], stats["obs_rms.var"]
        if (self.obs_var < 0).any():
            i = int(np.flatnonzero(self.obs_var < 0)[0])
            raise PolicyLoadError(
                f"{path}: tensor obs_rms.var has negative values (e.g. index {i}: "
                f"{self.obs_var[i]:g}); a variance is >= 0"
            )
        if (self.obs_var + self.epsilon <= 0).any():
            raise PolicyLoadError(
                f"{path}: obs_rms.var + normalize.epsilon is 0 somewhere (division by zero)"
            )
        self.actor.eval()

    def reset(self, env_ids: np.ndarray | None = None) -> None:
        """Stateless (the action filter lives outside)."""

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        z = (obs - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs)

    @torch.no_grad()
    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape[-1:] != (obs_layout.SIZE,):  # (a longer vector would reshape into rows)
            raise ValueError(
                f"observations must have {obs_layout.SIZE} entries (obs_layout "
                f"{obs_layout.VERSION}), not shape {obs.shape}"
            )
        obs = obs.reshape(-1, obs_layout.SIZE)
        x = torch.as_tensor(self.normalize(obs), dtype=torch.float32)
        out = self.actor(x).numpy().astype(np.float64)
        if not np.isfinite(out).all():  # cannot happen with the checked weights: never hide it
            raise FloatingPointError(f"the actor returned non-finite actions {out.tolist()}")
        return np.clip(out, -1.0, 1.0)


def action_mismatches(card: dict, scale: actions.ActionScale | None = None) -> list[str]:
    """How the action mapping a card's policy was trained with differs from `scale` (default:
    the contract's ActionScale, the one the simulator node applies): 'field: trained X, here Y'.

    Empty for a card that records no action scale (nothing to compare)."""
    trained = (((card or {}).get("config") or {}).get("env") or {}).get("action")
    if not isinstance(trained, dict):
        return []
    here = asdict(scale or actions.ActionScale())
    out = []
    for k, v in trained.items():
        if k not in here:
            continue
        try:
            if abs(float(v) - here[k]) > 1e-9:
                out.append(f"{k}: trained {float(v):g}, here {here[k]:g}")
        except (TypeError, ValueError):
            out.append(f"{k}: the card says {v!r} (not a number), here {here[k]:g}")
    return out


def load_policy(model_dir: str | Path = "models/ppo_grasp") -> LearnedPolicy:
    return LearnedPolicy(model_dir)
