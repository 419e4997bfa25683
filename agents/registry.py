"""The policy registry: names -> factories, and :func:`make_policy`.

    >>> from agents.registry import make_policy
    >>> policy = make_policy("heuristic", standoff_m=0.8)

An RLlib policy (``agents.train --engine rllib``) is a directory: the run's ``--out`` or
one of its checkpoints (``agents.cluster.policy``; needs the ``ray`` extra).

Names: ``random``, ``static``, ``scripted`` (``agents.baselines``), ``heuristic``,
``oracle`` (``agents.heuristic``), see :data:`POLICIES`; new ones are added with
:func:`register_policy`. Learned policies (a ``.zip`` path, or the name ``pretrained``) go
through :func:`load_learned_policy`, the hook for the SB3 loader (``agents.learned``).

Dependencies run one way: the policy modules know nothing of the registry; the registry
imports them, and the evaluator, the trainer and the warm start ask the registry.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from agents import learned
from agents.baselines import RandomPolicy, ScriptedPolicy, StaticPolicy
from agents.heuristic import HeuristicPolicy, OraclePolicy
from agents.protocol import Policy
from common.pairs import parse_pairs

PolicyFactory = Callable[..., Policy]

POLICIES: dict[str, PolicyFactory] = {
    "random": RandomPolicy,
    "static": StaticPolicy,
    "scripted": ScriptedPolicy,
    "heuristic": HeuristicPolicy,
    "oracle": OraclePolicy,
}


def register_policy(name: str, factory: PolicyFactory) -> None:
    """Make ``make_policy(name, **kwargs)`` return ``factory(**kwargs)``."""
    if not isinstance(name, str) or not name or name.endswith(".zip") or name in learned.SHIPPED:
        raise ValueError(
            f"policy name must be a non-empty string, not a shipped policy's "
            f"({', '.join(learned.SHIPPED)}) and not ending in .zip, got {name!r}"
        )
    POLICIES[name] = factory


def load_learned_policy(path: str | Path, **kwargs: Any) -> Policy:
    """A learned (Stable-Baselines3 ``.zip``) policy: ``agents.learned.load_learned_policy``.

    Loading an SB3 archive runs code from it (it may hold pickled objects): load only
    files you trust. ``kwargs`` are not used by learned policies and must be empty.
    """
    if kwargs:
        raise ValueError(f"learned policies take no options, got {sorted(kwargs)}")
    return learned.load_learned_policy(path)


def policy_names() -> list[str]:
    """All names :func:`make_policy` accepts (besides ``.zip`` paths)."""
    return sorted(POLICIES) + list(learned.SHIPPED)


def parse_options(options: Sequence[str], flag: str) -> dict[str, Any]:
    """``["standoff_m=0.7", ...]`` -> ``{"standoff_m": 0.7, ...}`` for the command-line
    ``flag`` (e.g. ``--policy-option``); each VALUE is parsed as JSON when it is valid JSON,
    else kept as a string.

    Raises:
        ValueError: an option without ``=``, with an empty or non-identifier name, or a
            name given twice (the message names the flag and the option).
    """
    return parse_pairs(options, flag, _json_or_text)


def _json_or_text(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def make_policy(name: str, **kwargs: Any) -> Policy:
    """A policy by name: a registered one, ``pretrained``, a path ending in ``.zip``, or an
    RLlib run or checkpoint directory.

    Raises:
        ValueError: For an unknown name (the message lists the allowed names).
        FileNotFoundError: For a learned policy whose file does not exist.
        ModuleNotFoundError: For an RLlib policy without the ``ray`` extra.
    """
    if not isinstance(name, str):
        raise ValueError(f"policy name must be a string, got {name!r}")
    from agents.cluster import policy as rllib_policy  # (imports no Ray)

    if rllib_policy.is_rllib_policy(name):
        if kwargs:
            raise ValueError(f"learned policies take no options, got {sorted(kwargs)}")
        return rllib_policy.load_rllib_policy(name)
    if name in learned.SHIPPED:
        return load_learned_policy(name, **kwargs)
    if name.endswith(".zip"):
        return load_learned_policy(name, **kwargs)
    if name not in POLICIES:
        raise ValueError(
            f"unknown policy {name!r}; allowed: {', '.join(policy_names())}, "
            f"a path to a .zip file or an RLlib run or checkpoint directory"
        )
    return POLICIES[name](**kwargs)


__all__ = [
    "POLICIES",
    "PolicyFactory",
    "load_learned_policy",
    "make_policy",
    "parse_options",
    "policy_names",
    "register_policy",
]
