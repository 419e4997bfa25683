"""An RLlib checkpoint of ``agents.train --engine rllib`` as a policy: :class:`RllibPolicy`.

    >>> from agents.cluster.policy import load_rllib_policy
    >>> policy = load_rllib_policy("runs/rllib")      # the run's --out: its final checkpoint

A checkpoint directory (RLlib's ``Algorithm.save_to_path`` layout) holds a
``policy_meta.json`` of this project (``engine: rllib``; the fields of
``agents.learned.policy_meta``, and ``timesteps``), written inside it before the directory
gets its name, so a directory of that name is whole. A run's ``--out`` holds
``policy_meta.json`` too, naming its final checkpoint (``checkpoint``, relative).

Only the shared RLModule is loaded (``learner_group/learner/rl_module/shared``), with
torch, in this process: no cluster. Actions are deterministic (the mean of the Gaussian the
module outputs), clipped to the action space ``[-1, 1]``.

Security: RLlib checkpoints hold Python pickles, and loading one runs code from it: only
load checkpoints you trust.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

import envs
from agents import learned
from envs import observations as obs_table

ENGINE = "rllib"
MODULE_ID = "shared"
MODULE_PATH = Path("learner_group") / "learner" / "rl_module" / MODULE_ID
RLLIB_MARKER = "rllib_checkpoint.json"
"""The file RLlib writes at the top of every checkpoint."""


def rllib_meta(scenario: str, env_overrides: Mapping[str, Any], timesteps: int) -> dict[str, Any]:
    """The ``policy_meta.json`` of a checkpoint after ``timesteps`` robot steps."""
    meta = learned.policy_meta("shared", scenario, env_overrides, algorithm="PPO")
    return {**meta, "engine": ENGINE, "module_id": MODULE_ID, "timesteps": int(timesteps)}


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path} is not a readable JSON file ({exc})") from None


def is_rllib_policy(path: str | Path) -> bool:
    """Whether ``path`` is a directory that asks to be read as an RLlib policy: an RLlib
    checkpoint, or a directory whose ``policy_meta.json`` says ``engine: rllib``."""
    path = Path(path)
    if not path.is_dir():
        return False
    if (path / RLLIB_MARKER).is_file():
        return True
    meta = path / learned.META_NAME
    if not meta.is_file():
        return False
    try:
        return json.loads(meta.read_text()).get("engine") == ENGINE
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError):
        return False


def resolve_checkpoint(path: str | Path) -> Path:
    """The checkpoint directory of ``path``: itself, or the final checkpoint its
    ``policy_meta.json`` names (a run's ``--out``).

    Raises:
        FileNotFoundError: The directory, or the checkpoint it names, is missing.
        ValueError: It is not a checkpoint of this project's RLlib training.
    """
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"RLlib policy directory {path} not found")
    meta_path = path / learned.META_NAME
    if (path / RLLIB_MARKER).is_file():
        if not meta_path.is_file():
            raise ValueError(
                f"{path} is an RLlib checkpoint but not one of `agents.train --engine rllib` "
                f"(it has no {learned.META_NAME}): its env and observation are unknown"
            )
        return path
    if not meta_path.is_file():
        raise ValueError(f"{path} holds neither an RLlib checkpoint nor a {learned.META_NAME}")
    meta = _read_json(meta_path)
    name = meta.get("checkpoint") if isinstance(meta, dict) else None
    if not isinstance(name, str) or not name:
        raise ValueError(f"{meta_path} names no final checkpoint ('checkpoint' is {name!r})")
    checkpoint = path / name
    if not (checkpoint / RLLIB_MARKER).is_file():
        raise FileNotFoundError(
            f"{meta_path} names the checkpoint {checkpoint}, which is missing or not an "
            f"RLlib checkpoint (the run may not have finished; its checkpoints/ holds the "
            f"periodic ones)"
        )
    return checkpoint


def read_checkpoint_meta(checkpoint: Path) -> dict[str, Any]:
    """The validated ``policy_meta.json`` of a checkpoint directory.

    Raises:
        ValueError: It is not valid, not of the rllib engine, or does not fit this env
            (``agents.learned.read_policy_meta``'s checks).
    """
    meta = learned.read_policy_meta(checkpoint / RLLIB_MARKER)  # reads the file beside it
    if meta.get("engine") != ENGINE or meta.get("mode") != "shared" or meta.get("prior") != "none":
        raise ValueError(
            f"{checkpoint / learned.META_NAME}: not an RLlib shared policy (engine "
            f"{meta.get('engine')!r}, mode {meta.get('mode')!r}, prior {meta.get('prior')!r})"
        )
    return meta


def load_module(checkpoint: Path, obs_size: int = obs_table.SIZE) -> Any:
    """The shared RLModule of ``checkpoint``, in inference mode.

    Raises:
        ValueError: The module's files are missing or cannot be loaded (a damaged
            checkpoint), or its spaces are not this env's (observations of ``obs_size``).
    """
    from ray.rllib.core.rl_module.rl_module import RLModule

    module_dir = checkpoint / MODULE_PATH
    if not module_dir.is_dir():
        raise ValueError(f"{checkpoint} is damaged: its module directory {MODULE_PATH} is missing")
    try:
        module = RLModule.from_checkpoint(module_dir)
    except Exception as exc:  # RLlib raises whatever unpickling or torch raises
        raise ValueError(
            f"{checkpoint} is damaged: its module cannot be loaded ({type(exc).__name__}: {exc})"
        ) from None
    obs_shape = tuple(getattr(module.observation_space, "shape", ()) or ())
    act_shape = tuple(getattr(module.action_space, "shape", ()) or ())
    if obs_shape != (obs_size,) or act_shape != (2,):
        raise ValueError(
            f"{checkpoint} is a module for observations {obs_shape} and actions {act_shape}, "
            f"this env has ({obs_size},) and (2,): a checkpoint of another env"
        )
    module.eval()
    return module


class RllibPolicy:
    """An RLlib RLModule applied to every robot's own observation (shared parameters).

    Args:
        module: A torch RLModule whose ``forward_inference`` gives ``action_dist_inputs``
            (the Gaussian's mean, then its log standard deviation).
        meta: The checkpoint's ``policy_meta.json`` content.
    """

    def __init__(self, module: Any, meta: Mapping[str, Any] | None = None) -> None:
        self.module = module
        self.meta = dict(meta or {})
        self.agents = list(envs.AGENTS)
        self.obs_size = learned.meta_obs_size(self.meta)

    def reset(self, env: Any, seed: int | None = None) -> None:
        """Check that ``env`` has the robots and observation size of the policy."""
        note = obs_table.layout_note(self.meta)
        learned.check_env(env, self.agents, self.obs_size, note)

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """One float32 ``(speed, turn)`` in ``[-1, 1]`` per agent in ``observations``."""
        import torch

        names = list(observations)
        if not names:
            return {}
        batch = np.stack([np.asarray(observations[a], dtype=np.float32) for a in names])
        with torch.no_grad():
            out = self.module.forward_inference({"obs": torch.from_numpy(batch)})
        mean = out["action_dist_inputs"][:, :2].cpu().numpy()
        actions = np.clip(mean, -1.0, 1.0).astype(np.float32)
        return {a: actions[i] for i, a in enumerate(names)}


def load_rllib_policy(path: str | Path) -> RllibPolicy:
    """:class:`RllibPolicy` of a checkpoint directory or of a run's ``--out`` (its final
    checkpoint). Needs the ``ray`` extra (for RLlib's module classes), not a cluster.

    Raises:
        ModuleNotFoundError: Without the ``ray`` extra.
        FileNotFoundError, ValueError: See :func:`resolve_checkpoint`,
            :func:`read_checkpoint_meta` and :func:`load_module`.
    """
    from agents.cluster import require_ray

    checkpoint = resolve_checkpoint(path)
    meta = read_checkpoint_meta(checkpoint)
    require_ray()
    return RllibPolicy(load_module(checkpoint, learned.meta_obs_size(meta)), meta)


__all__ = [
    "ENGINE",
    "MODULE_ID",
    "MODULE_PATH",
    "RllibPolicy",
    "is_rllib_policy",
    "load_module",
    "load_rllib_policy",
    "read_checkpoint_meta",
    "resolve_checkpoint",
    "rllib_meta",
]
