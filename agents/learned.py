"""Load a policy trained by ``agents.train`` and apply it to the parallel env.

    >>> import envs
    >>> from agents.learned import load_learned_policy
    >>> policy = load_learned_policy("runs/train/model.zip")   # or "pretrained"
    >>> env = envs.parallel_env(policy.meta["scenario"], **policy.meta["env_overrides"])
    >>> obs, _ = env.reset(seed=0)
    >>> policy.reset(env, seed=0)
    >>> while env.agents:
    ...     obs, *_ = env.step(policy.act(obs))

A trained policy is a directory entry pair: ``model.zip`` (the SB3 archive) and
``policy_meta.json`` beside it (algorithm, mode, scenario, observation size and fields, env
overrides, normalisation; written by ``agents.train``). ``pretrained`` is the pair shipped in
``agents/pretrained/``. The metadata's ``algorithm`` (:data:`ALGORITHMS`: ``PPO`` or ``SAC``)
picks the SB3 class that loads the archive; metadata written before SAC existed has none
and means PPO. A policy trained with ``--normalize obs`` or ``obs+reward`` (the metadata's
``normalize``) has a third file, ``model_vecnormalize.npz`` (:func:`normalizer_path`, a
plain array file of SB3's ``VecNormalize`` statistics, :func:`save_normalizer`): its
observation statistics, applied frozen before every prediction (the reward statistics are
not used at evaluation). A policy trained with ``--frame-stack K`` (the metadata's
``frame_stack``, 1 when absent) sees the last ``K`` inputs of its stream side by side,
oldest first, zeros before the episode's first (then normalised, with statistics of that
stacked input), as SB3's ``VecFrameStack`` gives them in training: :class:`LearnedPolicy`
keeps that history per robot and clears it on ``reset``. The metadata's ``speed_range``
(``full`` when absent) says how the action becomes the command (``agents.actions``).

The metadata's ``env_overrides`` always hold ``paint_floor`` as read: metadata written before
it was recorded has none and means False (the rendered floor), so the example above builds
the env the policy was trained in.

Modes: ``shared`` (one policy applied to every robot's own observation, one batched
``predict`` over the three) and ``central`` (one policy on the concatenated observations,
robot_0 first; its 6-d action is split into the three ``(speed, turn)`` commands).
Actions are deterministic (the policy's mean), clipped to ``[-1, 1]``. A policy trained
with ``--prior heuristic`` (``"prior"`` in its metadata) is a residual on the heuristic: it
runs a fresh :class:`agents.heuristic.HeuristicPolicy` beside the network and commands
``clip(heuristic + residual_scale * network, -1, 1)`` (see ``agents.residual``).

Security: an SB3 ``.zip`` may contain pickled Python objects, and loading it can run code
from it; a SAC run's ``*_replay_buffer.pkl`` is a Python pickle, which runs code when
loaded too (the ``*_vecnormalize.npz`` statistics are plain arrays). Only load files you
trust (your own runs, the shipped ``pretrained``).
"""

from __future__ import annotations

import json
import zipfile
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import envs
from agents.actions import check_speed_range, to_commands
from agents.residual import (
    DEFAULT_RESIDUAL_SCALE,
    HeuristicPrior,
    check_prior,
    policy_obs_size,
)
from agents.vecnormalize import (
    NORMALIZER_ARRAYS,
    load_normalizer,
    normalizer_path,
    save_normalizer,
)
from common.checks import check_choice, check_number
from envs import observations as obs_table

MODES = ("shared", "central")
ALGORITHMS = ("PPO", "SAC")
"""The Stable-Baselines3 classes a learned policy can be (``policy_meta.json``'s
``algorithm``)."""
NORMALIZATIONS = ("none", "obs", "obs+reward")
"""``--normalize``: none, the observations, or the observations and the rewards (SB3's
``VecNormalize``; only the observation statistics matter at evaluation)."""
META_NAME = "policy_meta.json"
META_FORMAT = 1
MAX_FRAME_STACK = 16
"""The most inputs a policy may see at once (``--frame-stack``)."""
PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
PRETRAINED_MODEL = PRETRAINED_DIR / "model.zip"
SHIPPED: dict[str, Path] = {
    "pretrained": PRETRAINED_MODEL,  # a SAC residual on the default heuristic
    "pretrained-scratch": PRETRAINED_DIR / "scratch" / "model.zip",  # no prior, no cloning
}
"""The shipped policies by name (``agents/pretrained/``, package data)."""
# Entries every SB3 model archive holds.
_SB3_ENTRIES = ("data", "policy.pth")


def policy_meta(
    mode: str,
    scenario: str,
    env_overrides: Mapping[str, Any],
    prior: str = "none",
    residual_scale: float = DEFAULT_RESIDUAL_SCALE,
    prior_options: Mapping[str, Any] | None = None,
    algorithm: str = "PPO",
    normalize: str = "none",
    frame_stack: int = 1,
    speed_range: str = "full",
) -> dict[str, Any]:
    """The ``policy_meta.json`` content for a policy trained by ``algorithm`` (one of
    :data:`ALGORITHMS`) in ``mode`` on ``scenario`` (with ``prior``: see ``agents.residual``;
    ``normalize``: one of :data:`NORMALIZATIONS`; ``frame_stack``: the inputs it sees at
    once, see the module docstring; ``speed_range``: see ``agents.actions``)."""
    check_choice("mode", mode, MODES)
    check_speed_range(speed_range, prior)
    check_choice("algorithm", algorithm, ALGORITHMS)
    check_choice("normalize", normalize, NORMALIZATIONS)
    check_frame_stack("frame_stack", frame_stack)
    check_prior(prior, residual_scale, mode, prior_options)
    layout = obs_table.layout_of(env_overrides)  # (the ring's and the track's columns)
    return {
        "format": META_FORMAT,
        "algorithm": algorithm,
        "normalize": normalize,
        "frame_stack": int(frame_stack),
        "speed_range": speed_range,
        "mode": mode,
        "scenario": scenario,
        "agents": list(envs.AGENTS),
        "obs_size": obs_table.observation_size(**layout),
        "observation_fields": [f.name for f in obs_table.observation_fields(**layout)],
        "action_size": 2,
        "env_overrides": dict(env_overrides),
        "prior": prior,
        "residual_scale": float(residual_scale),
        "prior_options": dict(prior_options or {}),
    }


def check_frame_stack(name: str, value: Any) -> None:
    """Raise a ``ValueError`` naming ``name`` unless ``value`` is an int in
    ``[1, MAX_FRAME_STACK]`` (``common.checks.check_number``)."""
    check_number(name, value, 1, MAX_FRAME_STACK, integer=True, numpy_scalars=False)


def write_policy_meta(directory: str | Path, meta: Mapping[str, Any]) -> Path:
    """Write ``meta`` as ``directory/policy_meta.json``; return the path."""
    path = Path(directory) / META_NAME
    path.write_text(json.dumps(dict(meta), indent=2, sort_keys=True) + "\n")
    return path


def read_policy_meta(model_path: str | Path) -> dict[str, Any]:
    """The validated ``policy_meta.json`` beside ``model_path``.

    Raises:
        FileNotFoundError: When it is missing.
        ValueError: When it is not valid JSON or does not fit this version of the env.
    """
    path = Path(model_path).with_name(META_NAME)
    if not path.is_file():
        raise FileNotFoundError(
            f"{path} not found: a learned policy needs the {META_NAME} that agents.train "
            f"writes beside {Path(model_path).name}"
        )
    try:
        meta = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path} is not a valid JSON file: {exc}") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{path} must hold a JSON object, got {type(meta).__name__}")
    problems = []
    if meta.get("format") != META_FORMAT:
        problems.append(f"format must be {META_FORMAT}, got {meta.get('format')!r}")
    meta.setdefault("algorithm", "PPO")  # written before SAC existed
    meta.setdefault("normalize", "none")  # written before normalisation existed
    meta.setdefault("frame_stack", 1)  # written before frame stacking existed
    try:
        check_frame_stack("frame_stack", meta["frame_stack"])
    except ValueError as exc:
        problems.append(str(exc))
    if meta["algorithm"] not in ALGORITHMS:
        problems.append(f"algorithm must be one of {list(ALGORITHMS)}, got {meta['algorithm']!r}")
    if meta["normalize"] not in NORMALIZATIONS:
        problems.append(
            f"normalize must be one of {list(NORMALIZATIONS)}, got {meta['normalize']!r}"
        )
    if meta.get("mode") not in MODES:
        problems.append(f"mode must be one of {list(MODES)}, got {meta.get('mode')!r}")
    if meta.get("scenario") not in envs.SCENARIOS:
        problems.append(
            f"scenario must be one of {list(envs.SCENARIOS)}, got {meta.get('scenario')!r}"
        )
    if meta.get("agents") != list(envs.AGENTS):
        problems.append(f"agents must be {list(envs.AGENTS)}, got {meta.get('agents')!r}")
    layout = obs_table.layout_of(meta.get("env_overrides"))
    if meta.get("obs_size") != obs_table.observation_size(**layout):
        problems.append(
            f"obs_size is {meta.get('obs_size')!r} but this env's observation has "
            f"{obs_table.observation_size(**layout)} fields with {layout} (retrain the policy)"
        )
    elif meta.get("observation_fields") != [f.name for f in obs_table.observation_fields(**layout)]:
        problems.append(
            "observation_fields differ from this env's observation layout (retrain the policy)"
        )
    if meta.get("action_size") != 2:
        problems.append(f"action_size must be 2, got {meta.get('action_size')!r}")
    if not isinstance(meta.get("env_overrides"), dict):
        problems.append("env_overrides must be a JSON object")
    else:  # written before the floor was recorded, when it was always rendered
        meta["env_overrides"].setdefault("paint_floor", False)
    meta.setdefault("prior", "none")  # written before priors existed
    meta.setdefault("residual_scale", DEFAULT_RESIDUAL_SCALE)
    meta.setdefault("prior_options", {})  # written before prior options existed
    meta.setdefault("speed_range", "full")  # written before speed ranges existed
    try:
        check_prior(meta["prior"], meta["residual_scale"], meta.get("mode"), meta["prior_options"])
        check_speed_range(meta["speed_range"], meta["prior"])
    except ValueError as exc:
        problems.append(str(exc))
    if problems:
        raise ValueError(f"{path}: " + "; ".join(problems))
    return meta


def check_archive(path: Path) -> None:
    if not path.exists():
        raise FileNotFoundError(f"policy file {path} not found")
    if not path.is_file():
        raise ValueError(f"policy path {path} is not a file (expected a model .zip)")
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            bad = archive.testzip()
    except (zipfile.BadZipFile, OSError, EOFError, zlib.error) as exc:
        raise ValueError(
            f"{path} is not a readable zip archive ({exc}); expected a "
            f"Stable-Baselines3 model .zip written by agents.train"
        ) from None
    missing = [n for n in _SB3_ENTRIES if n not in names]
    if missing:
        raise ValueError(
            f"{path} is not a Stable-Baselines3 model archive (missing "
            f"{missing}); expected a model .zip written by agents.train"
        )
    if bad is not None:
        raise ValueError(f"{path} is corrupt (bad CRC in entry {bad!r})")


def load_model(path: str | Path, algorithm: str = "PPO", env: Any = None, **kwargs: Any) -> Any:
    """``<algorithm>.load(path, env, device="cpu")`` (``algorithm`` one of
    :data:`ALGORITHMS`) with clear errors; see the module's security note (loading runs code
    from the archive).

    Raises:
        FileNotFoundError: When ``path`` does not exist.
        ValueError: For an unknown ``algorithm``, or when ``path`` is not a loadable SB3
            archive of that algorithm (or does not fit ``env``).
    """
    import stable_baselines3

    check_choice("algorithm", algorithm, ALGORITHMS)
    path = Path(path)
    check_archive(path)
    try:
        return getattr(stable_baselines3, algorithm).load(path, env=env, device="cpu", **kwargs)
    except Exception as exc:  # torch/zipfile/pickle errors: report them in one line
        raise ValueError(
            f"could not load the {algorithm} model {path}: {type(exc).__name__}: {exc}"
        ) from None


def load_ppo(path: str | Path, env: Any = None, **kwargs: Any) -> Any:
    """:func:`load_model` of a PPO archive."""
    return load_model(path, "PPO", env, **kwargs)


def replay_buffer_path(model_path: str | Path) -> Path:
    """Where the replay buffer of the SAC archive ``X.zip`` is: ``X_replay_buffer.pkl``."""
    path = Path(model_path)
    return path.with_name(f"{path.stem}_replay_buffer.pkl")


def resolve_policy_path(path_or_name: str | Path) -> Path:
    """A shipped name (:data:`SHIPPED`) -> its model; a directory -> its ``model.zip``; else
    the path."""
    if isinstance(path_or_name, str) and path_or_name in SHIPPED:
        model = SHIPPED[path_or_name]
        if not model.is_file():
            raise FileNotFoundError(
                f"the policy {path_or_name!r} is not shipped in this installation ({model} "
                f"not found). Train one with `python -m agents.train --timesteps 200000 "
                f"--scenario hard --out runs/train` and copy runs/train/model.zip and "
                f"runs/train/{META_NAME} to {model.parent}/, or pass the path of a model.zip"
            )
        return model
    if not isinstance(path_or_name, (str, Path)):
        raise ValueError(
            f"policy must be 'pretrained' or a path to a model .zip, got {path_or_name!r}"
        )
    path = Path(path_or_name)
    if path.is_dir():
        path = path / "model.zip"
    return path


def meta_obs_size(meta: Mapping[str, Any]) -> int:
    """The env observation size of a policy with metadata ``meta``: its ``obs_size``
    (:func:`read_policy_meta` checks it against the ring), else the size its proximity ring
    in ``env_overrides`` gives (``obs_table.SIZE`` without one)."""
    if "obs_size" in meta:
        return int(meta["obs_size"])
    return obs_table.observation_size(**obs_table.layout_of(meta.get("env_overrides")))


def check_env(
    env: Any, agents: Sequence[str], obs_size: int = obs_table.SIZE, note: str = ""
) -> None:
    """Raise a ``ValueError`` unless the parallel ``env`` has the robots ``agents`` a learned
    policy was trained for and its observation size ``obs_size`` (an object without
    ``possible_agents`` is not checked); the error ends with ``note`` (the policy's sensors,
    ``obs_table.layout_note``)."""
    found = getattr(env, "possible_agents", None)
    if found is None:
        return
    if list(found) != list(agents):
        raise ValueError(
            f"the policy was trained for agents {list(agents)}, the env has {list(found)}"
        )
    shape = tuple(env.observation_space(agents[0]).shape)
    if shape != (obs_size,):
        raise ValueError(
            f"the policy expects observations of shape ({obs_size},){note}, the env gives {shape}"
        )


class LearnedPolicy:
    """A trained SB3 model applied to the three robots (see the module docstring).

    Args:
        model: An SB3 model with ``predict`` (e.g. a loaded ``PPO`` or ``SAC``).
        mode: ``shared`` or ``central``.
        meta: The policy metadata (``policy_meta.json``); optional.
        normalizer: The observation statistics (an SB3 ``VecNormalize``, e.g. from
            :func:`load_normalizer`) whose ``normalize_obs`` is applied to the network's
            input before every prediction; needed when ``meta`` has a ``normalize`` other
            than ``none``. Only read, never updated.
    """

    def __init__(
        self,
        model: Any,
        mode: str,
        meta: Mapping[str, Any] | None = None,
        normalizer: Any = None,
    ) -> None:
        check_choice("mode", mode, MODES)
        self.model = model
        self.mode = mode
        self.meta = dict(meta) if meta is not None else {}
        normalize = self.meta.get("normalize", "none")
        check_choice("normalize", normalize, NORMALIZATIONS)
        if (normalize == "none") != (normalizer is None):
            raise ValueError(
                f"the policy metadata has normalize {normalize!r}: pass its observation "
                f"statistics as normalizer exactly when it is not 'none', got "
                f"{type(normalizer).__name__}"
            )
        self.normalizer = normalizer
        self.frame_stack = self.meta.get("frame_stack", 1)
        check_frame_stack("frame_stack", self.frame_stack)
        self._history: dict[str, np.ndarray] = {}
        self.agents = list(envs.AGENTS)
        self.prior_name = str(self.meta.get("prior", "none"))
        self.speed_range = self.meta.get("speed_range", "full")
        check_speed_range(self.speed_range, self.prior_name)
        scale = self.meta.get("residual_scale", DEFAULT_RESIDUAL_SCALE)
        options = self.meta.get("prior_options") or {}
        check_prior(self.prior_name, scale, mode, options)
        self.prior = HeuristicPrior(scale, options) if self.prior_name == "heuristic" else None
        n = len(self.agents)
        self.obs_size = meta_obs_size(self.meta)
        size = policy_obs_size(self.prior_name, self.obs_size)
        frame = (size,) if mode == "shared" else (n * size,)
        want_obs = (self.frame_stack * frame[0],)
        want_act = (2,) if mode == "shared" else (2 * n,)
        obs_shape = tuple(model.observation_space.shape)
        act_shape = tuple(model.action_space.shape)
        if obs_shape != want_obs or act_shape != want_act:
            raise ValueError(
                f"a {mode} policy needs observation shape {want_obs} and action shape "
                f"{want_act}; the model has {obs_shape} and {act_shape}"
            )
        if normalizer is not None and tuple(normalizer.obs_rms.mean.shape) != want_obs:
            raise ValueError(
                f"the observation statistics have shape {tuple(normalizer.obs_rms.mean.shape)}, "
                f"the {mode} policy's input {want_obs}"
            )

    def reset(self, env: Any, seed: int | None = None) -> None:
        """Check that ``env`` has the robots and observation size the policy was trained on;
        start a new episode (the stacked inputs' history is cleared)."""
        check_env(env, self.agents, self.obs_size, obs_table.layout_note(self.meta))
        self._history = {}
        if self.prior is not None:
            self.prior.reset(env, seed=seed)

    def _predict(self, batch: np.ndarray, streams: Sequence[str]) -> np.ndarray:
        """The actions for ``batch``, one row per stream in ``streams`` (robot names, or
        ``central``), after stacking each row on its stream's history and normalising."""
        if self.frame_stack > 1:
            rows = []
            for name, row in zip(streams, np.asarray(batch, dtype=np.float32), strict=True):
                past = self._history.get(name)
                if past is None:
                    past = np.zeros(self.frame_stack * row.size, dtype=np.float32)
                self._history[name] = np.concatenate([past[row.size :], row])
                rows.append(self._history[name])
            batch = np.stack(rows)
        if self.normalizer is not None:  # (normalize_obs reads the statistics only)
            batch = self.normalizer.normalize_obs(batch)
        actions, _ = self.model.predict(batch, deterministic=True)
        return to_commands(actions, self.speed_range)  # (clipped to [-1, 1])

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """One float32 ``(speed, turn)`` command in ``[-1, 1]`` per agent in ``observations``."""
        if self.mode == "shared":
            names: Sequence[str] = list(observations)
            if not names:
                return {}
            if self.prior is not None:  # a residual on the heuristic (agents.residual)
                inputs = self.prior.observe(observations)
                batch = np.stack([inputs[a] for a in names])
                actions = self._predict(batch, names)
                return self.prior.commands({a: actions[i] for i, a in enumerate(names)})
            batch = np.stack([np.asarray(observations[a], dtype=np.float32) for a in names])
            actions = self._predict(batch, names)
            return {a: actions[i] for i, a in enumerate(names)}
        missing = [a for a in self.agents if a not in observations]
        if missing:
            raise ValueError(f"a central policy needs every robot's observation; missing {missing}")
        joint = np.concatenate([np.asarray(observations[a], dtype=np.float32) for a in self.agents])
        action = self._predict(joint[None], ["central"])[0]
        return {a: action[2 * j : 2 * j + 2].copy() for j, a in enumerate(self.agents)}


def load_learned_policy(path_or_name: str | Path) -> LearnedPolicy:
    """A :class:`LearnedPolicy` from a ``model.zip`` (with ``policy_meta.json`` beside it), a
    run directory holding both, or ``"pretrained"``.

    The metadata's ``algorithm`` picks the SB3 class (PPO when it has none) and its
    ``normalize`` whether the statistics beside the archive (:func:`normalizer_path`) are
    loaded. Loading runs code from the archive and from the statistics' pickle (see the
    module docstring): only load trusted files.

    Raises:
        FileNotFoundError: The model, its ``policy_meta.json`` or its normalisation
            statistics are missing (for ``pretrained``: with how to train and install one).
        ValueError: Naming the file when it is corrupt, not an SB3 archive of its metadata's
            algorithm, or does not match its metadata or this env.
    """
    path = resolve_policy_path(path_or_name)
    check_archive(path)
    meta = read_policy_meta(path)
    model = load_model(path, meta["algorithm"])
    normalizer = None
    if meta["normalize"] != "none":
        normalizer = load_normalizer(normalizer_path(path))
    try:
        return LearnedPolicy(model, meta["mode"], meta, normalizer)
    except ValueError as exc:
        raise ValueError(f"{path} does not match its {META_NAME}: {exc}") from None


__all__ = [
    "check_env",
    "check_frame_stack",
    "MAX_FRAME_STACK",
    "ALGORITHMS",
    "META_NAME",
    "MODES",
    "NORMALIZATIONS",
    "check_archive",
    "PRETRAINED_DIR",
    "PRETRAINED_MODEL",
    "LearnedPolicy",
    "load_learned_policy",
    "load_model",
    "load_normalizer",
    "save_normalizer",
    "NORMALIZER_ARRAYS",
    "load_ppo",
    "normalizer_path",
    "policy_meta",
    "read_policy_meta",
    "meta_obs_size",
    "replay_buffer_path",
    "resolve_policy_path",
    "write_policy_meta",
]
