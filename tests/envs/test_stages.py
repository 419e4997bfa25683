"""The env's stage timers (what benchmarks/throughput.py reads): disjoint parts of the step."""

from time import perf_counter

import numpy as np

import envs


def test_stage_seconds_are_disjoint_parts_of_the_steps_they_time():
    env = envs.parallel_env("hard", max_cycles=30)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    before, before_p = env.stage_seconds(), env.perception_stages()
    start = perf_counter()
    for _ in range(12):
        env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
    wall = perf_counter() - start
    spent = {k: v - before[k] for k, v in env.stage_seconds().items()}
    percep = {k: v - before_p[k] for k, v in env.perception_stages().items()}
    env.close()
    # what the benchmark reads: the floor's two stages and the perception stage it splits
    assert {"world", "render", "perception"} <= set(spent)
    assert all(v >= 0.0 for v in spent.values())
    assert spent["world"] > 0.0 and spent["render"] > 0.0 and spent["perception"] > 0.0
    # no stage counts time another one counts too: together they fit in the steps' time,
    # and the perception stages inside the perception stage
    assert sum(spent.values()) <= wall
    assert sum(percep.values()) <= spent["perception"] + 1e-9
