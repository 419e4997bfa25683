"""Scale out on Ray: RLlib training, RLlib policies, evaluation episodes as Ray tasks.

Everything here needs the optional extra (``pip install -e ".[ray]"``); the rest of the
project never imports Ray. The modules:

- :mod:`agents.cluster.connect`: joining a cluster (``--address``) or starting a local one;
- :mod:`agents.cluster.env`: the parallel env as an RLlib ``MultiAgentEnv`` class that a
  checkpoint can rebuild in a fresh process;
- :mod:`agents.cluster.policy`: an RLlib checkpoint as an :class:`agents.protocol.Policy`
  (its RLModule loaded directly, no cluster needed);
- :mod:`agents.cluster.train`: ``python -m agents.train --engine rllib``;
- :mod:`agents.cluster.evaluate`: ``python -m agents.evaluate --workers N``.
"""

RAY_EXTRA = 'pip install -e ".[ray]"'
"""How to install what this package needs (Ray RLlib, pinned in ``pyproject.toml``)."""


def require_ray() -> None:
    """Raise a clear ``ModuleNotFoundError`` when Ray RLlib is not installed."""
    try:
        import ray  # noqa: F401
        import ray.rllib  # noqa: F401
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(
            f"this needs Ray RLlib, which is an optional extra: {RAY_EXTRA} ({exc})"
        ) from None


__all__ = ["RAY_EXTRA", "require_ray"]
