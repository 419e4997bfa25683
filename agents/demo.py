"""``make demo``: one seeded episode of the ``hard`` scenario, rendered to an MP4.

Usage: ``python -m agents.demo --out runs/demo [--scenario hard] [--seed 0]``
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import numpy as np

import envs


def wander_action(t: int, j: int) -> np.ndarray:
    """A simple moving policy: drive forward while sweeping the heading."""
    return np.array([0.5, np.sin(0.08 * t + 2.0 * j)], dtype=np.float32)


def run(scenario: str, seed: int, out: Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    env = envs.parallel_env(scenario, render_mode="rgb_array")
    env.reset(seed=seed)
    frame = env.render()
    video_path = out / "episode.mp4"
    writer = cv2.VideoWriter(str(video_path), cv2.VideoWriter_fourcc(*"mp4v"),
                             env.metadata["render_fps"], (frame.shape[1], frame.shape[0]))
    rewards, seen, collisions, t = [], [], 0, 0
    start = time.perf_counter()
    while env.agents:
        actions = {a: wander_action(t, j) for j, a in enumerate(env.agents)}
        _, rew, _, _, infos = env.step(actions)
        rewards.append(rew["robot_0"])
        seen.append(any(i["ground_truth"]["visible_fraction"] > 0 for i in infos.values()))
        collisions += sum(i["collided"] for i in infos.values())
        writer.write(env.render()[..., ::-1])
        t += 1
    elapsed = time.perf_counter() - start
    writer.release()
    env.close()
    summary = {"scenario": scenario, "seed": seed, "steps": t,
               "mean_reward": float(np.mean(rewards)),
               "target_seen_fraction": float(np.mean(seen)), "collisions": int(collisions),
               "steps_per_s_with_video": t / elapsed, "video": str(video_path)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="hard", choices=envs.SCENARIOS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/demo"))
    args = parser.parse_args(argv)
    summary = run(args.scenario, args.seed, args.out)
    for k, v in summary.items():
        print(f"{k:>24}: {v:.3f}" if isinstance(v, float) else f"{k:>24}: {v}")


if __name__ == "__main__":
    main()
