"""Inference of the trained policy: torch + numpy only (no training library).

A model directory holds `policy.safetensors` (the actor's layers and the observation
normaliser's statistics; tensors only, nothing that can run code) and `policy.json`, the model
card (config, observation-layout version, steps, wall time, git commit, evaluation results).
Loading checks the layout version and the tensors' shapes and fails with a message naming the
file on any mismatch or corruption.
"""

from __future__ import annotations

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


def build_actor(
    obs_size: int, hidden: list[int], act_size: int, activation: str
) -> torch.nn.Sequential:
    """The paper's actor: a fully connected network with two hidden layers (Fig. 2)."""
    act = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[activation]
    layers: list[torch.nn.Module] = []
    size = obs_size
    for h in hidden:
        layers += [torch.nn.Linear(size, h), act()]
        size = h
    layers.append(torch.nn.Linear(size, act_size))
    return torch.nn.Sequential(*layers)


def read_card(model_dir: str | Path) -> dict:
    path = Path(model_dir) / CARD
    try:
        return json.loads(path.read_text())
    except FileNotFoundError as e:
        raise PolicyLoadError(f"{path}: model card not found") from e
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise PolicyLoadError(f"{path}: not a valid JSON model card ({e})") from e


class LearnedPolicy:
    """obs (E, SIZE) -> deterministic normalised actions (E, 7), as the policy node needs."""

    def __init__(self, model_dir: str | Path):
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        model_dir = Path(model_dir)
        self.card = read_card(model_dir)
        version = self.card.get("obs_layout_version")
        if version != obs_layout.VERSION:
            raise PolicyLoadError(
                f"{model_dir / CARD}: observation layout {version!r} does not match this code's "
                f"{obs_layout.VERSION!r}; retrain or check out the matching version"
            )
        path = model_dir / WEIGHTS
        try:
            tensors = load_file(str(path))
        except FileNotFoundError as e:
            raise PolicyLoadError(f"{path}: weights not found") from e
        except (SafetensorError, OSError, ValueError) as e:
            raise PolicyLoadError(f"{path}: corrupt weights file ({e})") from e
        arch = self.card.get("actor", {})
        hidden = list(arch.get("hidden", [256, 256]))
        self.actor = build_actor(
            obs_layout.SIZE, hidden, actions.ACTION_SIZE, arch.get("activation", "tanh")
        )
        state = {k[len("actor.") :]: v for k, v in tensors.items() if k.startswith("actor.")}
        try:
            self.actor.load_state_dict(state, strict=True)
        except RuntimeError as e:
            raise PolicyLoadError(f"{path}: weights do not fit the card's actor ({e})") from e
        try:
            self.obs_mean = tensors["obs_rms.mean"].double().numpy()
            self.obs_var = tensors["obs_rms.var"].double().numpy()
        except KeyError as e:
            raise PolicyLoadError(f"{path}: missing normaliser statistics {e}") from e
        if self.obs_mean.shape != (obs_layout.SIZE,):
            raise PolicyLoadError(f"{path}: normaliser has shape {self.obs_mean.shape}")
        norm = self.card.get("normalize", {})
        self.clip_obs = float(norm.get("clip_obs", 10.0))
        self.epsilon = float(norm.get("epsilon", 1e-8))
        self.actor.eval()

    def reset(self, env_ids: np.ndarray | None = None) -> None:
        """Stateless (the action filter lives outside)."""

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        z = (obs - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs)

    @torch.no_grad()
    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64).reshape(-1, obs_layout.SIZE)
        x = torch.as_tensor(self.normalize(obs), dtype=torch.float32)
        return np.clip(self.actor(x).numpy().astype(np.float64), -1.0, 1.0)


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
