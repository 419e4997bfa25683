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


def _run(frames=None, steps=25):
    # random commands on hard, seed 1; with ``frames``, the world's render hands back a
    # previous run's frames instead of rendering (as benchmarks/throughput.py --replay does)
    env = envs.parallel_env("hard", max_cycles=steps + 1)
    env.reset(seed=1)
    render, recorded = env.world.render, []
    if frames is None:
        env.world.render = lambda j: recorded.append(render(j)) or recorded[-1]
    else:
        replayed = iter(frames)
        env.world.render = lambda j: next(replayed)
    rng = np.random.default_rng(1)
    out = []
    for _ in range(steps):
        obs, rewards, _, _, infos = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        out.append((np.stack([obs[a] for a in sorted(obs)]).tobytes(), repr(rewards), repr(infos)))
    env.close()
    return out, recorded


def test_replayed_frames_give_the_same_steps_as_rendering_them():
    # The step depends on the renderer only through its frames (perception reads the image,
    # ground truth the mask), so the benchmark's replay measures the same work.
    live, frames = _run()
    replayed, _ = _run(frames)
    assert any("'decision': True" in info for _, _, info in live)  # (the fusion did decide)
    assert replayed == live
