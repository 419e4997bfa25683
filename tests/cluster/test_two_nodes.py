"""A simulated cluster (ray.cluster_utils.Cluster: a head and a worker node on this machine,
on 127.0.0.1): training joins it by its address, puts one env runner on each node and
completes its iterations."""

import pytest

pytest.importorskip("ray.rllib")

import ray  # noqa: E402
from ray.cluster_utils import Cluster  # noqa: E402

from agents.cluster import train as rllib_train  # noqa: E402

pytestmark = pytest.mark.slow


def test_env_runners_on_two_nodes_train(no_ray_running, tmp_path):
    cluster = Cluster(
        initialize_head=True,
        head_node_args={"num_cpus": 1, "include_dashboard": False},
    )
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        assert cluster.address.startswith("127.0.0.1:")
        nodes = []

        def on_iteration(algo, t):
            if not nodes:
                nodes.extend(
                    algo.env_runner_group.foreach_env_runner(
                        lambda runner: ray.get_runtime_context().get_node_id(),
                        local_env_runner=False,
                    )
                )

        config = rllib_train.RllibTrainConfig(
            timesteps=2 * 180,
            out=tmp_path / "run",
            scenario="clear",
            max_cycles=30,
            train_batch_size=180,
            minibatch_size=90,
            num_epochs=1,
            eval_episodes=0,
            checkpoint_every=0,
            num_env_runners=2,
            address=cluster.address,
        )
        result = rllib_train.train(config, on_iteration=on_iteration)
        alive = {n["NodeID"] for n in ray.nodes() if n["Alive"]}
        assert len(alive) == 2
        assert len(nodes) == 2 and set(nodes) == alive  # one runner on each node
        assert result.iterations >= 2 and result.timesteps >= 360
        assert (tmp_path / "run" / "final" / "rllib_checkpoint.json").is_file()
    finally:
        ray.shutdown()
        cluster.shutdown()
