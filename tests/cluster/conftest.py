"""Ray settings of the cluster tests: every Ray process on 127.0.0.1 (no traffic to any other
address), no usage statistics, no auth token written under the home directory, no
dashboard (``agents.cluster.connect`` starts local instances without one)."""

import os

import pytest

os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
os.environ["RAY_AUTH_MODE"] = "disabled"


@pytest.fixture
def no_ray_running():
    """Shut Ray down after the test (and make sure none runs before it)."""
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        ray.shutdown()
    yield ray
    if ray.is_initialized():
        ray.shutdown()
