"""Throughput of the env step against its floor, over cores, and with PPO and SAC learning.

Usage::

    python benchmarks/throughput.py [--json FILE] [--steps N] [--rounds R] [--scaling] [--replay]

Measured in one run on the same seeded ``hard`` scene at the default resolution (ratios are
what count on a noisy shared machine). Every figure without ``painted`` in its name is of the
rendered floor (``paint_floor=False``, passed explicitly: the env's default is the painted
floor), so these keep the meaning they had before painting was the default; the
``painted_*`` figures are of the painted floor, timed in the same rounds:

- ``floor_steps_per_s``: move the world and render the three cameras, nothing else;
- ``env_steps_per_s``: the full env step (perception, fusion, observations, ground truth);
- ``ratio`` = env / floor, and a per-stage breakdown of the step in ms (medians); floor
  and env alternate in ``--rounds`` rounds of ``--steps`` steps; each rate is its best
  round, as with ``timeit`` (interference from other jobs only slows a round down), and
  ``ratio_median`` (median of the per-round ratios), ``ratio_min`` and ``ratio_max`` show
  the spread; ``ratio_paired`` (median over the rounds) divides the floor's own work
  timed inside the env's steps (its ``world`` and ``render`` stages) by the step time: the
  same quotient from one loop, so the machine's drift between the floor's loop and the
  env's loop (other jobs on a shared machine) does not enter it;
- ``painted_floor_steps_per_s``, ``painted_env_steps_per_s``, ``painted_ratio`` and
  ``painted_render_ms_per_frame``: the same with the floor painted into the frames
  instead of rendered (``EnvConfig.paint_floor``, ``envs.floor``), timed in the same
  rounds, and ``painted_env_speedup``, the median of each round's painted env rate over
  its rendered one: the floor itself gets cheaper, so the ratio falls as the env speeds up;
  also ``painted_vec_agent_steps_per_s``, ``painted_ppo_agent_steps_per_s`` and
  ``painted_sac_agent_steps_per_s`` (the 2-process VecEnv, PPO and SAC on it, painted, in
  the same 3 rounds as theirs), and ``painted_vec_speedup``, ``painted_ppo_speedup`` and
  ``painted_sac_speedup``, the median of each round's painted rate over its rendered one;
- ``vec_agent_steps_per_s``: the shared-parameter VecEnv (one stream per robot) with
  ``--vec-copies`` env copies (default 4) on 2 worker processes, ``vec_speedup_2proc``
  against the same copies in one process (medians of 3 alternating runs each); also
  ``vec_speedup_2proc_1copy``: 2 copies, one per worker, against 1 copy in-process (the
  lock-step VecEnv waits for the slower worker each step, and one copy's step time varies
  more than the sum over two);
- ``machine_speedup_2proc``: what the machine gives two processes that do not talk to
  each other: two processes, each stepping ``--vec-copies / 2`` copies in-process for
  ``--steps / 40`` seconds from a common start, against one such process alone (medians of
  3 runs, alternating with the VecEnv's); the ceiling of ``vec_speedup_2proc`` on this
  machine. ``vec_efficiency_2proc`` (median over the rounds of each round's
  ``vec_speedup_2proc`` / ``machine_speedup_2proc``) is the share of it that the VecEnv
  reaches (its pipes and lock-step waits cost the rest);
- ``ppo_agent_steps_per_s``: PPO learning on that 2-process VecEnv (median of 3 runs, one
  per round), and ``ppo_to_vec_ratio``, the median of each round's PPO rate over the same
  round's ``vec_agent_steps_per_s`` (one PPO run of a few seconds on a drifting machine
  swung by a third between the benchmark's runs);
- ``sac_agent_steps_per_s``: SAC learning on that 2-process VecEnv as ``agents.train --algo
  sac`` sets it up (``agents.training``'s VecEnv and model, its default
  ``SAC_HYPERPARAMETERS``: a gradient step of batch 256 after every VecEnv step), timed after
  the ``learning_starts`` steps of random actions (median of 3 runs, one per round, each of
  ``3 * --steps`` robot steps, as PPO's);
- ``heuristic_ratio`` (with ``heuristic_env_steps_per_s``, ``heuristic_floor_steps_per_s``
  and the stages): the same floor/env comparison with the ``heuristic`` policy driving
  instead of random commands (its floor replays the applied commands). Random commands
  rarely keep a lock, so the trackers seldom run; under a policy that follows the target
  they run most of the time.

``--replay`` adds the step's overhead (ms per step beyond its ``world`` and ``render``
stages) live and with the run's rendered frames replayed from memory, the same trajectory
with the renderer no longer running between the steps (``live_overhead_ms_per_step``,
``replay_overhead_ms_per_step``, medians of ``--rounds`` alternating pairs), and the ratios
they give on the live floor (``live_ratio``, ``replay_ratio``): the renderer evicts the rest
of the step's code and data from the caches, and the difference is what that costs.

``--scaling`` adds how the step cost grows with the camera resolution (64x48 to 320x240)
and with the number of look-alikes (the table in ``benchmarks/README.md``; each row is the
best of 3 alternating rounds of ``--steps / 3`` steps).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import envs  # noqa: E402
from common.versions import with_versions  # noqa: E402
from envs.world import NUM_ROBOTS  # noqa: E402


def _actions(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-1, 1, (NUM_ROBOTS, 2))


def floor_steps_per_s(
    steps: int, seed: int, actions: np.ndarray | None = None, *, paint_floor: bool, **overrides
) -> tuple[float, float]:
    """Move the world and render the three cameras, nothing else. ``actions`` (steps, 3, 2)
    replays recorded commands (the same camera poses as the env run that made them);
    otherwise uniform random commands. ``paint_floor``: ``EnvConfig.paint_floor``."""
    env = envs.parallel_env("hard", paint_floor=paint_floor, **overrides)
    env.reset(seed=seed)
    world = env.world
    rng = np.random.default_rng(0)
    render_s = 0.0
    start = time.perf_counter()
    for t in range(steps):
        world.move_robots(_actions(rng) if actions is None else actions[t])
        world.advance_objects()
        t0 = time.perf_counter()
        for j in range(NUM_ROBOTS):
            world.render(j)
        render_s += time.perf_counter() - t0
    total = time.perf_counter() - start
    env.close()
    return steps / total, 1000.0 * render_s / (steps * NUM_ROBOTS)


def env_steps_per_s(
    steps: int, seed: int, policy: str | None = None, *, paint_floor: bool, **overrides
) -> tuple[float, dict[str, float], np.ndarray]:
    """Full env steps per second, the per-stage breakdown in ms per step, and the commands
    applied (steps, 3, 2). With ``policy`` (a baseline name, e.g. ``heuristic``) its actions
    drive the robots and only ``env.step`` is timed; otherwise uniform random commands."""
    env = envs.parallel_env("hard", max_cycles=steps + 1, paint_floor=paint_floor, **overrides)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    agents = env.possible_agents
    pol = None
    if policy is not None:
        from agents.policies import make_policy

        pol = make_policy(policy)
        pol.reset(env, seed=seed)
    applied = np.zeros((steps, NUM_ROBOTS, 2))
    before, before_p = env.stage_seconds(), env.perception_stages()
    total = 0.0
    start = time.perf_counter()
    for t in range(steps):
        if pol is None:
            a = _actions(rng)
            env.step({agent: a[j] for j, agent in enumerate(agents)})
            applied[t] = a
        else:
            action = pol.act(obs)
            applied[t] = env.validate_actions(action)  # the commands the step applies
            t0 = time.perf_counter()
            obs = env.step(action)[0]
            total += time.perf_counter() - t0
    if pol is None:
        total = time.perf_counter() - start
    stages = {k: v - before[k] for k, v in env.stage_seconds().items()}
    percep = {k: v - before_p[k] for k, v in env.perception_stages().items()}
    env.close()
    ms = {k: 1000.0 * v / steps for k, v in stages.items() if k != "perception"}
    ms.update({f"perception.{k}": 1000.0 * v / steps for k, v in percep.items()})
    ms["perception.other"] = 1000.0 * (stages["perception"] - sum(percep.values())) / steps
    ms["glue"] = 1000.0 * total / steps - sum(ms.values())
    return steps / total, ms, applied


def _overhead_run(steps: int, seed: int, frames: list | None = None) -> tuple[float, float, list]:
    """One run of ``steps`` env steps with random commands: the overhead (ms per step beyond
    the step's own ``world`` and ``render`` stages), the floor's ms per step (those two
    stages), and the rendered frames. With ``frames`` (a previous run's, same seed) the
    world's render hands them back instead of rendering: the trajectory is the same bit
    for bit, but the renderer no longer runs between the steps. The floor is rendered:
    the renderer's cost is what this measures."""
    env = envs.parallel_env("hard", max_cycles=steps + 1, paint_floor=False)
    env.reset(seed=seed)
    world = env.world
    render = world.render
    recorded: list = []
    if frames is None:

        def record(j: int):
            recorded.append(render(j))
            return recorded[-1]

        world.render = record
    else:
        replayed = iter(frames)
        world.render = lambda j: next(replayed)
    rng = np.random.default_rng(0)
    agents = env.possible_agents
    before = env.stage_seconds()
    total = 0.0
    for _ in range(steps):
        a = _actions(rng)
        t0 = time.perf_counter()
        env.step({agent: a[j] for j, agent in enumerate(agents)})
        total += time.perf_counter() - t0
    stages = {k: v - before[k] for k, v in env.stage_seconds().items()}
    env.close()
    floor = stages["world"] + stages["render"]
    return 1000.0 * (total - floor) / steps, 1000.0 * floor / steps, recorded


def replay_overheads(steps: int, seed: int, rounds: int) -> dict[str, float]:
    """The step's overhead live and with its rendered frames replayed from memory (see
    ``_overhead_run``), medians of ``rounds`` alternating pairs. The renderer runs first in
    every live step and evicts the rest of the step's code and data from the caches; the
    difference is what that costs. ``replay_ratio`` puts the replayed overhead on the live
    floor: the ratio the step would have without that interference."""
    live, replay, floors = [], [], []
    frames = _overhead_run(steps, seed)[2]
    for _ in range(rounds):
        over, floor, _ = _overhead_run(steps, seed)
        live.append(over)
        floors.append(floor)
        replay.append(_overhead_run(steps, seed, frames)[0])
    floor, live_ms, replay_ms = (float(np.median(v)) for v in (floors, live, replay))
    return {
        "live_overhead_ms_per_step": live_ms,
        "replay_overhead_ms_per_step": replay_ms,
        "live_ratio": floor / (floor + live_ms),
        "replay_ratio": floor / (floor + replay_ms),
    }


def vec_agent_steps_per_s(
    n_envs: int, steps: int, seed: int, n_workers: int = 0, *, paint_floor: bool, **overrides
) -> float:
    """Robot steps/s of ``n_envs`` copies on ``n_workers`` processes (0: in this process);
    ``paint_floor`` and ``overrides``: ``EnvConfig`` fields."""
    from agents.sb3_vec import MultiRobotVecEnv

    vec = MultiRobotVecEnv(
        "hard",
        n_envs=n_envs,
        seed=seed,
        subprocess=n_workers > 0,
        n_workers=max(1, n_workers),
        paint_floor=paint_floor,
        **overrides,
    )
    rng = np.random.default_rng(0)
    vec.reset()
    actions = rng.uniform(-1, 1, (vec.num_envs, 2)).astype(np.float32)
    vec.step(actions)  # warm-up: workers started and first frames rendered
    start = time.perf_counter()
    for _ in range(steps):
        vec.step(actions)
    total = time.perf_counter() - start
    vec.close()
    return steps * vec.num_envs / total


def _steady_rate(n_copies: int, seed: int, duration_s: float, barrier, results) -> None:
    """Child process of :func:`concurrent_agent_steps_per_s`: robot steps/s of
    ``n_copies`` in-process copies (the floor rendered, as the VecEnv figures it bounds),
    stepped for ``duration_s`` once every child is ready."""
    from agents.sb3_vec import MultiRobotVecEnv

    vec = MultiRobotVecEnv("hard", n_envs=n_copies, seed=seed, subprocess=False, paint_floor=False)
    vec.reset()
    actions = np.random.default_rng(0).uniform(-1, 1, (vec.num_envs, 2)).astype(np.float32)
    vec.step(actions)  # warm-up, as in vec_agent_steps_per_s
    barrier.wait()
    start = time.perf_counter()
    steps = 0
    while time.perf_counter() - start < duration_s:
        vec.step(actions)
        steps += 1
    results.put(steps * vec.num_envs / (time.perf_counter() - start))
    vec.close()


def concurrent_agent_steps_per_s(
    processes: int, n_copies: int, seed: int, duration_s: float
) -> float:
    """Summed robot steps/s of ``processes`` processes that do not talk to each other, each
    stepping ``n_copies`` copies in-process for ``duration_s`` from a common start. Two
    against one is what the machine's cores give: no pipes and no lock-step, the ceiling of
    ``vec_speedup_2proc`` on this machine."""
    import multiprocessing as mp
    import queue

    ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
    barrier, results = ctx.Barrier(processes), ctx.Queue()
    children = [
        ctx.Process(
            target=_steady_rate, args=(n_copies, seed, duration_s, barrier, results), daemon=True
        )
        for _ in range(processes)
    ]
    for child in children:
        child.start()
    deadline = time.perf_counter() + 120.0 + 2.0 * duration_s
    rates: list[float] = []
    try:
        while len(rates) < processes:
            try:
                rates.append(results.get(timeout=1.0))
            except queue.Empty:
                failed = any(child.exitcode not in (None, 0) for child in children)
                if failed or time.perf_counter() > deadline:
                    raise RuntimeError(
                        "a concurrent_agent_steps_per_s process gave no rate (exit codes "
                        f"{[child.exitcode for child in children]}; None: still running)"
                    ) from None
    finally:
        for child in children:
            child.join(timeout=30.0)
            if child.is_alive():
                child.terminate()
    return sum(rates)


def ppo_agent_steps_per_s(
    n_envs: int, timesteps: int, seed: int, n_workers: int, *, paint_floor: bool
) -> float:
    """Robot steps/s of PPO learning (a small PPO of its own: 4 epochs, minibatches of 64)
    on ``n_envs`` copies on ``n_workers`` processes, after a warm-up rollout and update."""
    import torch
    from stable_baselines3 import PPO

    from agents.sb3_vec import MultiRobotVecEnv

    torch.set_num_threads(1)
    vec = MultiRobotVecEnv(
        "hard", n_envs=n_envs, seed=seed, n_workers=n_workers, paint_floor=paint_floor
    )
    n_steps = max(16, timesteps // vec.num_envs // 2)
    model = PPO(
        "MlpPolicy",
        vec,
        n_steps=n_steps,
        batch_size=min(64, n_steps * vec.num_envs),
        n_epochs=4,
        seed=seed,
        verbose=0,
        device="cpu",
    )
    model.learn(n_steps * vec.num_envs)  # warm-up rollout and update
    start = time.perf_counter()
    model.learn(2 * n_steps * vec.num_envs, reset_num_timesteps=False)
    total = time.perf_counter() - start
    vec.close()
    return 2 * n_steps * vec.num_envs / total


def sac_agent_steps_per_s(
    n_envs: int, timesteps: int, seed: int, n_workers: int, *, paint_floor: bool
) -> float:
    """Robot steps/s of SAC learning as ``python -m agents.train --algo sac`` sets it up
    (``agents.training``'s VecEnv and model, its default settings
    ``SAC_HYPERPARAMETERS``) on ``n_envs`` copies on ``n_workers`` processes.

    The ``learning_starts`` timesteps of uniform random actions come first, untimed (a
    warm-up, as PPO's first rollout): every timed VecEnv step has its gradient step.
    """
    import tempfile

    import torch

    from agents.training.config import TrainConfig
    from agents.training.loop import make_training_env, new_model

    torch.set_num_threads(1)  # as agents.train
    with tempfile.TemporaryDirectory() as out:  # (nothing is written: no train() call)
        c = TrainConfig(
            timesteps=timesteps,
            out=out,
            scenario="hard",
            seed=seed,
            algo="sac",
            n_envs=n_envs,
            n_workers=n_workers,
            paint_floor=paint_floor,
        )
        venv = make_training_env(
            c.mode, c.scenario, c.n_envs, c.seed, c.env_overrides(), n_workers=c.n_workers
        )
        try:
            model = new_model(c, venv)
            model.learn(model.learning_starts + venv.num_envs)
            before = model.num_timesteps
            start = time.perf_counter()
            model.learn(timesteps, reset_num_timesteps=False)
            total = time.perf_counter() - start
            trained = model.num_timesteps - before
        finally:
            venv.close()
    return trained / total


def _paired_ratio(stage_ms: dict[str, float], steps_per_s: float) -> float:
    """The floor's share of the env step, both timed in the same steps: the ``world``
    and ``render`` stages over the whole step time."""
    return (stage_ms["world"] + stage_ms["render"]) * steps_per_s / 1000.0


def _best_of(
    rounds: int, steps: int, seed: int, *, paint_floor: bool, **overrides
) -> tuple[float, float, float]:
    """Best floor and env rates of ``rounds`` alternating rounds, and the median render ms."""
    floors, fulls, renders = [], [], []
    for _ in range(rounds):
        floor, render_ms = floor_steps_per_s(steps, seed, paint_floor=paint_floor, **overrides)
        floors.append(floor)
        renders.append(render_ms)
        fulls.append(env_steps_per_s(steps, seed, paint_floor=paint_floor, **overrides)[0])
    return max(floors), max(fulls), float(np.median(renders))


def scaling(steps: int, seed: int, rounds: int = 3) -> dict[str, list[dict]]:
    """The step cost over resolutions and look-alike counts, with the floor rendered."""
    rows_res = []
    for w, h in ((64, 48), (128, 96), (192, 144), (256, 192), (320, 240)):
        # (the shipped models are trained on 128 x 96 images; this times the step only)
        size = dict(image_width=w, image_height=h, allow_model_mismatch=(w, h) != (128, 96))
        floor, full, render_ms = _best_of(rounds, steps, seed, paint_floor=False, **size)
        rows_res.append(
            {
                "resolution": f"{w}x{h}",
                "render_ms_per_frame": render_ms,
                "floor_steps_per_s": floor,
                "env_steps_per_s": full,
                "ratio": full / floor,
            }
        )
    rows_look = []
    for n in (0, 1, 2, 3, 4):
        counts = dict(
            num_shape_twins=n, num_colour_twins=n, num_near_twins=n, num_moving_lookalikes=min(n, 3)
        )
        floor, full, render_ms = _best_of(rounds, steps, seed, paint_floor=False, **counts)
        rows_look.append(
            {
                "lookalikes": 3 * n,
                "render_ms_per_frame": render_ms,
                "floor_steps_per_s": floor,
                "env_steps_per_s": full,
                "ratio": full / floor,
            }
        )
    return {"resolution": rows_res, "lookalikes": rows_look}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--rounds", type=int, default=5, help="alternating floor/env rounds; medians are reported"
    )
    parser.add_argument("--json", default=None)
    parser.add_argument("--no-vec", action="store_true", help="skip the VecEnv and PPO parts")
    parser.add_argument(
        "--vec-copies",
        type=int,
        default=4,
        help="env copies of the 2-process VecEnv (default: %(default)s)",
    )
    parser.add_argument("--scaling", action="store_true", help="resolution/look-alike tables")
    parser.add_argument(
        "--replay",
        action="store_true",
        help="also the overhead with the rendered frames replayed (the renderer's cache cost)",
    )
    args = parser.parse_args(argv)
    if args.steps < 10:
        parser.error(f"--steps must be >= 10, got {args.steps}")
    if args.rounds < 1:
        parser.error(f"--rounds must be >= 1, got {args.rounds}")
    if args.vec_copies < 2:
        parser.error(f"--vec-copies must be >= 2, got {args.vec_copies}")
    # The machine is shared and noisy: floor and env alternate in rounds. As with timeit,
    # each rate is its best round (the least disturbed one; interference only slows a
    # round down) and ``ratio`` is their quotient; ``ratio_median`` is the median of the
    # per-round ratios, ``ratio_min``/``ratio_max`` their spread. Stages: medians.
    # Each round also times the floor and the env with the floor painted (``paint_floor``),
    # so the two are compared within rounds.
    floors, fulls, renders, stage_rows = [], [], [], []
    p_floors, p_fulls, p_renders = [], [], []
    for _ in range(args.rounds):
        floor, render_ms = floor_steps_per_s(args.steps, args.seed, paint_floor=False)
        full, stages, _ = env_steps_per_s(args.steps, args.seed, paint_floor=False)
        floors.append(floor)
        fulls.append(full)
        renders.append(render_ms)
        stage_rows.append(stages)
        floor, render_ms = floor_steps_per_s(args.steps, args.seed, paint_floor=True)
        p_floors.append(floor)
        p_fulls.append(env_steps_per_s(args.steps, args.seed, paint_floor=True)[0])
        p_renders.append(render_ms)
    ratios = [f / b for f, b in zip(fulls, floors, strict=True)]
    stages = {k: float(np.median([row[k] for row in stage_rows])) for k in stage_rows[0]}
    paired = [_paired_ratio(row, full) for row, full in zip(stage_rows, fulls, strict=True)]
    result = {
        "scenario": "hard",
        "steps": args.steps,
        "rounds": args.rounds,
        "floor_steps_per_s": max(floors),
        "env_steps_per_s": max(fulls),
        "ratio": max(fulls) / max(floors),
        "ratio_median": float(np.median(ratios)),
        "ratio_min": min(ratios),
        "ratio_max": max(ratios),
        "ratio_paired": float(np.median(paired)),
        "render_ms_per_frame": float(np.median(renders)),
        "stage_ms_per_step": stages,
        "painted_floor_steps_per_s": max(p_floors),
        "painted_env_steps_per_s": max(p_fulls),
        "painted_ratio": max(p_fulls) / max(p_floors),
        "painted_render_ms_per_frame": float(np.median(p_renders)),
        # each round's painted env over the same round's rendered one
        "painted_env_speedup": float(
            np.median([p / f for p, f in zip(p_fulls, fulls, strict=True)])
        ),
    }
    # The same with the heuristic driving (trackers run most of the time, as under a
    # trained policy); its floor replays the commands the env applied, so the cameras see
    # the same views.
    h_floors, h_fulls, h_stage_rows = [], [], []
    for _ in range(args.rounds):
        full, h_stages, applied = env_steps_per_s(
            args.steps, args.seed, policy="heuristic", paint_floor=False
        )
        h_floors.append(
            floor_steps_per_s(args.steps, args.seed, actions=applied, paint_floor=False)[0]
        )
        h_fulls.append(full)
        h_stage_rows.append(h_stages)
    result.update(
        {
            "heuristic_floor_steps_per_s": max(h_floors),
            "heuristic_env_steps_per_s": max(h_fulls),
            "heuristic_ratio": max(h_fulls) / max(h_floors),
            "heuristic_ratio_paired": float(
                np.median([_paired_ratio(r, f) for r, f in zip(h_stage_rows, h_fulls, strict=True)])
            ),
            "heuristic_stage_ms_per_step": {
                k: float(np.median([row[k] for row in h_stage_rows])) for k in h_stage_rows[0]
            },
        }
    )
    if not args.no_vec:
        # The machine is shared and noisy: alternate the two set-ups and take medians.
        k = args.vec_copies
        vec_steps = max(5, args.steps // k)
        duration = max(2.0, args.steps / 40.0)
        learn_steps = args.steps * 3
        names = ("one", "two", "one_1", "two_1", "machine_1", "machine_2", "ppo", "sac")
        names += ("p_two", "p_ppo", "p_sac")  # the painted floor
        runs: dict[str, list[float]] = {name: [] for name in names}
        for _ in range(3):
            # the rendered floor (these fields' meaning from before painting was the default)
            rendered = dict(paint_floor=False)
            runs["one"].append(vec_agent_steps_per_s(k, vec_steps, args.seed, **rendered))
            runs["two"].append(vec_agent_steps_per_s(k, vec_steps, args.seed, 2, **rendered))
            runs["one_1"].append(vec_agent_steps_per_s(1, args.steps // 2, args.seed, **rendered))
            runs["two_1"].append(
                vec_agent_steps_per_s(2, args.steps // 2, args.seed, 2, **rendered)
            )
            runs["machine_1"].append(concurrent_agent_steps_per_s(1, k // 2, args.seed, duration))
            runs["machine_2"].append(concurrent_agent_steps_per_s(2, k // 2, args.seed, duration))
            runs["ppo"].append(ppo_agent_steps_per_s(k, learn_steps, args.seed, 2, **rendered))
            runs["sac"].append(sac_agent_steps_per_s(k, learn_steps, args.seed, 2, **rendered))
            # the VecEnv, PPO and SAC with the floor painted, in the same round
            painted = dict(paint_floor=True)
            runs["p_two"].append(vec_agent_steps_per_s(k, vec_steps, args.seed, 2, **painted))
            runs["p_ppo"].append(ppo_agent_steps_per_s(k, learn_steps, args.seed, 2, **painted))
            runs["p_sac"].append(sac_agent_steps_per_s(k, learn_steps, args.seed, 2, **painted))
        med = {name: float(np.median(v)) for name, v in runs.items()}
        # each round's quotients: the VecEnv's speedup over the machine's, PPO over the VecEnv
        efficiency = [
            (two / one) / (m2 / m1)
            for one, two, m1, m2 in zip(
                runs["one"], runs["two"], runs["machine_1"], runs["machine_2"], strict=True
            )
        ]
        ppo_ratio = [ppo / two for ppo, two in zip(runs["ppo"], runs["two"], strict=True)]

        def speedup(name: str) -> float:  # median of each round's painted / rendered rate
            pairs = zip(runs["p_" + name], runs[name], strict=True)
            return float(np.median([painted / rendered for painted, rendered in pairs]))

        result.update(
            {
                "vec_copies": k,
                "vec_agent_steps_per_s_1proc": med["one"],
                "vec_agent_steps_per_s": med["two"],
                "vec_speedup_2proc": med["two"] / med["one"],
                "vec_speedup_2proc_1copy": med["two_1"] / med["one_1"],
                "ppo_agent_steps_per_s": med["ppo"],
                "ppo_to_vec_ratio": float(np.median(ppo_ratio)),
                "machine_agent_steps_per_s_1proc": med["machine_1"],
                "machine_agent_steps_per_s_2proc": med["machine_2"],
                "machine_speedup_2proc": med["machine_2"] / med["machine_1"],
                "vec_efficiency_2proc": float(np.median(efficiency)),
                "sac_agent_steps_per_s": med["sac"],
                "painted_vec_agent_steps_per_s": med["p_two"],
                "painted_ppo_agent_steps_per_s": med["p_ppo"],
                "painted_sac_agent_steps_per_s": med["p_sac"],
                "painted_vec_speedup": speedup("two"),
                "painted_ppo_speedup": speedup("ppo"),
                "painted_sac_speedup": speedup("sac"),
            }
        )
    if args.replay:
        result.update(replay_overheads(args.steps, args.seed, args.rounds))
    if args.scaling:
        result["scaling"] = scaling(max(10, args.steps // 3), args.seed)
    for k, v in result.items():
        if isinstance(v, float):
            print(f"{k:>28}: {v:.3f}")
    print("stage breakdown (ms per env step; random commands | heuristic):")
    for k, v in stages.items():
        print(f"{k:>28}: {v:.2f} | {result['heuristic_stage_ms_per_step'][k]:.2f}")
    for name, rows in result.get("scaling", {}).items():
        print(f"scaling with {name}:")
        for row in rows:
            print(
                "   "
                + "  ".join(
                    f"{k}={v:.2f}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()
                )
            )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(with_versions(result), f, indent=2)
    return result


if __name__ == "__main__":
    main()
