"""Checkpoints: the networks, the optimiser, the counters and the config they were trained with.

One `torch.save` file (a dict of plain types and tensors, loaded with `weights_only=True`), written to a
temporary name and renamed, so a crash never leaves half a checkpoint under the real name. A missing,
corrupt, foreign or mismatched file raises CheckpointError saying which and what to do.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import torch

from qdp_policy.core.actions import ActionSpec
from qdp_policy.core.nets import NetConfig

FORMAT = "qdp-sdqn-checkpoint"
VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint cannot be used; the message names the file and the problem."""


def net_config_to_dict(cfg: NetConfig) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(cfg).items()}


def net_config_from_dict(data: dict[str, Any]) -> NetConfig:
    fields = {f.name for f in dataclasses.fields(NetConfig)}
    unknown = set(data) - fields
    if unknown:
        raise ValueError(f"unknown network config keys {sorted(unknown)}")
    return NetConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


def save_checkpoint(path: Path, *, net_state: dict, net_config: NetConfig, action: ActionSpec,
                    target_state: dict | None = None, optimizer_state: dict | None = None,
                    counters: dict[str, int] | None = None, train_config: dict[str, Any] | None = None,
                    history: list[dict[str, float]] | None = None) -> Path:
    """Write a checkpoint atomically; returns `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": FORMAT, "version": VERSION, "net_config": net_config_to_dict(net_config),
        "action": action.to_dict(), "net": net_state, "target": target_state, "optimizer": optimizer_state,
        "counters": dict(counters or {}), "train_config": train_config or {}, "history": history or [],
    }
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    torch.save(payload, tmp)
    tmp.replace(path)
    return path


def load_checkpoint(path: Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read and check a checkpoint; returns the payload with `net_config` and `action` as objects."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist; train one with `qdp_train` "
                              f"(docs/training.md) or pass the path of an existing .pt file")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # torch raises several types for a truncated or foreign file
        raise CheckpointError(f"checkpoint {path} is corrupt or not a torch file ({type(exc).__name__}: {exc}); "
                              f"re-download or retrain it") from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a qdp SDQN checkpoint (no format tag {FORMAT!r})")
    if payload.get("version") != VERSION:
        raise CheckpointError(f"{path} has checkpoint version {payload.get('version')}, this code reads {VERSION}")
    try:
        payload["net_config"] = net_config_from_dict(payload["net_config"])
        payload["action"] = ActionSpec.from_dict(payload["action"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: its recorded config is invalid: {exc}") from exc
    if payload["action"].num_values != payload["net_config"].num_theta:
        raise CheckpointError(f"{path}: the theta-net has {payload['net_config'].num_theta} outputs but the action "
                              f"spec lists {payload['action'].num_values} values")
    return payload


def load_net_state(net: torch.nn.Module, state: dict, path: Path) -> None:
    """Load weights, turning a shape or key mismatch into a CheckpointError."""
    try:
        net.load_state_dict(state)
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: weights do not fit the network its config describes: {exc}") from exc
