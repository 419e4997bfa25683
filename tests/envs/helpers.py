"""Small helpers shared by the env tests."""

import numpy as np

import envs
from envs.geometry import Obstacles


def rollout(env, steps, seed, policy_seed=123):
    """Run ``steps`` seeded random steps; return the list of (obs, rewards, infos)."""
    rng = np.random.default_rng(policy_seed)
    out = [env.reset(seed=seed)]
    for _ in range(steps):
        if not env.agents:
            break
        actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        obs, rew, _, _, infos = env.step(actions)
        out.append((obs, rew, infos))
    return out


def random_scene(rng):
    """Three oriented rectangles and two discs (static obstacles) and two circles of
    ``others`` (moving bodies) within 2.6 m of the origin, drawn from ``rng``."""
    rects = np.column_stack(
        [rng.uniform(-2, 2, (3, 2)), rng.uniform(0.1, 0.6, (3, 2)), rng.uniform(0, 3, 3)]
    )
    circles = np.column_stack([rng.uniform(-2, 2, (2, 2)), rng.uniform(0.1, 0.4, 2)])
    others = np.column_stack([rng.uniform(-2, 2, (2, 2)), rng.uniform(0.1, 0.3, 2)])
    return Obstacles(rects, circles), others


def same(a, b):
    """Exact (bit-identical) equality of nested obs/reward/info structures."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=False))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
    return a == b


def zero_actions(env):
    return {a: np.zeros(2, np.float32) for a in env.agents}


def relabelled_models(directory, rgb, image_size=(128, 96)):
    """A model directory of the shipped models relabelled as trained for a target of colour
    ``rgb`` (the H-S hue offset its own): for the mechanics of model checks, not accuracy.
    Returns the directory as a string."""
    import dataclasses

    from perception.features import feature_parameters, hs_hue_offset
    from perception.models import load_models
    from perception.target import TargetSpec, hue_anchor

    spec = TargetSpec(rgb, image_size, "relabelled for a test")
    directory.mkdir(parents=True, exist_ok=True)
    hog, hs = load_models()
    dataclasses.replace(hog, target=spec).save(directory / "hog.npz")
    params = feature_parameters("hs", hs_hue_offset(hue_anchor(rgb)))
    dataclasses.replace(hs, target=spec, feature_params=params).save(directory / "hs.npz")
    return str(directory)


__all__ = ["envs", "relabelled_models", "rollout", "same", "zero_actions"]
