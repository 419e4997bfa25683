"""Joining a Ray cluster or starting a local one, with a clear error when it is not there.

A local instance (no address) binds to the loopback interface only: it serves this machine
and needs no network (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` in the environment makes every
Ray process it starts use 127.0.0.1; ``RAY_USAGE_STATS_ENABLED=0`` keeps Ray's usage
statistics at home). Joining a cluster (``address``: ``HOST:PORT`` of a
head started with ``ray start --head``, or ``auto`` for the one ``ray start`` left on this
machine) first checks that something answers at ``HOST:PORT``, so an unreachable address is
an error naming it within seconds instead of a long hang inside Ray.
"""

from __future__ import annotations

import os
import socket
from typing import Any

from agents.cluster import require_ray

LOOPBACK_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}
"""Set in the environment before a local instance starts: every Ray process on 127.0.0.1,
and no usage statistics sent anywhere."""
CONNECT_TIMEOUT_S = 5.0


def check_address(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> tuple[str, int]:
    """``HOST:PORT`` -> ``(host, port)`` once a TCP connection to it succeeds.

    Raises:
        ValueError: When ``address`` is not ``HOST:PORT`` with a port in [1, 65535].
        ConnectionError: When nothing answers there (the message names the address, the
            cause and how to start a head).
    """
    host, sep, port_text = str(address).rpartition(":")
    if not sep or not host or not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
        raise ValueError(
            f"--address must be HOST:PORT of a Ray head (e.g. 127.0.0.1:6379) or 'auto', "
            f"got {address!r}"
        )
    port = int(port_text)
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except OSError as exc:
        cause = exc.strerror or type(exc).__name__
        raise ConnectionError(
            f"--address {address}: no Ray head answers there ({cause}); start one on that "
            f"machine with `ray start --head --port {port}`, or leave --address out to run "
            f"a local instance"
        ) from None
    return host, port


def connect(address: str | None = None, num_cpus: int | None = None) -> dict[str, Any]:
    """``ray.init`` for this project: join ``address`` or start a local instance.

    Does nothing when Ray is already initialised (a test's cluster, a caller's own
    ``ray.init``). A local instance gets ``num_cpus`` (default: all), no dashboard and the
    loopback interface only. Returns ``ray.cluster_resources()``.

    Raises:
        ModuleNotFoundError: Without the ``ray`` extra.
        ValueError, ConnectionError: From :func:`check_address`.
    """
    require_ray()
    import ray

    if ray.is_initialized():
        return dict(ray.cluster_resources())
    if address is not None and address != "auto":
        check_address(address)
        ray.init(address=address, log_to_driver=False)
    elif address == "auto":
        try:
            ray.init(address="auto", log_to_driver=False)
        except ConnectionError as exc:
            raise ConnectionError(
                f"--address auto: no Ray instance runs on this machine ({exc}); start one "
                f"with `ray start --head`"
            ) from None
    else:
        if num_cpus is not None and (isinstance(num_cpus, bool) or int(num_cpus) < 1):
            raise ValueError(f"num_cpus must be an integer >= 1, got {num_cpus!r}")
        os.environ.update(LOOPBACK_ENV)
        ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
    return dict(ray.cluster_resources())


def shutdown() -> None:
    """``ray.shutdown()`` if Ray is initialised."""
    import ray

    if ray.is_initialized():
        ray.shutdown()


__all__ = ["CONNECT_TIMEOUT_S", "LOOPBACK_ENV", "check_address", "connect", "shutdown"]
