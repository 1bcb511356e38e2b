"""Turn a stable-baselines3 PPO model + VecNormalize statistics into the shipped policy format.

`policy.safetensors` holds `actor.*` (the Gaussian policy's mean network: the two hidden layers
and the action layer, as in `grasp_policy_node.policy.build_actor`) and `obs_rms.mean/var`;
`policy.json` is the model card. Inference (`LearnedPolicy`) needs neither SB3 nor pickle.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from grasp_msgs_py import obs_layout
from grasp_policy_node.policy import CARD, WEIGHTS, LearnedPolicy


def actor_layers(model) -> dict[str, torch.nn.Linear]:
    """The SB3 policy's mean network by shipped name: `actor.0`, `actor.2`, ... (the hidden
    layers, then the action layer; the odd indices are the activations)."""
    pol = model.policy
    linear = [m for m in pol.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    return {f"actor.{2 * i}": layer for i, layer in enumerate(linear + [pol.action_net])}


def actor_tensors(model, obs_mean: np.ndarray, obs_var: np.ndarray) -> dict[str, torch.Tensor]:
    out: dict[str, torch.Tensor] = {}
    for name, layer in actor_layers(model).items():
        out[f"{name}.weight"] = layer.weight.detach().cpu().float().contiguous()
        out[f"{name}.bias"] = layer.bias.detach().cpu().float().contiguous()
    # the statistics of S (an asymmetric critic's privileged entries follow it; the actor's not)
    n = obs_layout.SIZE
    out["obs_rms.mean"] = torch.as_tensor(np.asarray(obs_mean, dtype=np.float64)[:n])
    out["obs_rms.var"] = torch.as_tensor(np.asarray(obs_var, dtype=np.float64)[:n])
    return out


def load_actor(model, venv, model_dir: str | Path) -> None:
    """The inverse of `actor_tensors`: a shipped policy's actor and observation statistics into
    an SB3 model and its VecNormalize (a warm start; the critic and log std stay the model's)."""
    LearnedPolicy(model_dir)  # the card, layout version and weights check out first
    w = load_file(str(Path(model_dir) / WEIGHTS))
    with torch.no_grad():
        for name, layer in actor_layers(model).items():
            for part in ("weight", "bias"):
                src = w[f"{name}.{part}"]
                dst = getattr(layer, part)
                if src.shape != dst.shape:
                    raise ValueError(
                        f"{model_dir}: {name}.{part} has shape "
                        f"{tuple(src.shape)}, the model {tuple(dst.shape)}"
                    )
                dst.copy_(src)
    n = obs_layout.SIZE  # S's statistics; a privileged block's stay the venv's
    venv.obs_rms.mean[:n] = w["obs_rms.mean"].numpy().astype(np.float64)
    venv.obs_rms.var[:n] = w["obs_rms.var"].numpy().astype(np.float64)


def git_commit() -> str:
    """HEAD of the checkout this code runs from, with "-dirty" if tracked files differ."""
    here = Path(__file__).parent
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True, cwd=here
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
            cwd=here,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("-dirty" if dirty.strip() else "")


def export_policy(model, obs_mean, obs_var, out_dir: str | Path, card: dict) -> Path:
    """Write policy.safetensors + policy.json to out_dir (created); returns the directory."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    save_file(actor_tensors(model, obs_mean, obs_var), str(out / WEIGHTS))
    full = {"obs_layout_version": obs_layout.VERSION, "obs_layout": obs_layout.describe(), **card}
    (out / CARD).write_text(json.dumps(full, indent=2, sort_keys=True, default=float) + "\n")
    LearnedPolicy(out)  # fails here, not at deployment, if anything does not load
    return out
