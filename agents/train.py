"""Train a PPO or SAC policy for the three robots (Stable-Baselines3).

Usage::

    python -m agents.train --timesteps 200000 --scenario hard --seed 0 --out runs/train \\
        [--algo ppo|sac] [--mode shared|central] [--n-envs 2] \\
        [--reward-mode confidence|visibility|contribution] [--normalize none|obs|obs+reward] \\
        [--frame-stack 1] [--eval-every 10000] [--eval-episodes 3] [--checkpoint-every 50000] \\
        [--tensorboard [DIR]] [--resume PATH.zip] [--max-cycles N] [--no-paint-floor] \\
        [--model-dir DIR] [--set NAME=VALUE ...] [--no-progress] \\
        [--prior none|heuristic] [--residual-scale 0.5] [--prior-option NAME=VALUE ...] \\
        [--init random|heuristic] [--bc-episodes 12] [--learning-rate LR] [--n-workers W] \\
        [--buffer-size N] [--learning-starts N] [--gradient-steps N]   # (SAC only)

Modes:

- ``shared`` (default): one policy for all robots (parameter sharing). Each robot is one
  sample stream of :class:`agents.sb3_vec.MultiRobotVecEnv`, so ``num_envs = 3 * n_envs``
  and **one timestep is one robot's step** (an env step is 3 timesteps).
- ``central``: one policy on the joint observation and joint 6-d action
  (:class:`agents.central.CentralTrackingEnv`); ``num_envs = n_envs`` and one timestep is
  one env step (3 robot steps).

Both use the team reward. Env copies run in worker processes when ``--n-envs > 1``. The
floor is painted into the camera frames (``EnvConfig.paint_floor``, the env's default, about
1.5x the env's steps/s); ``--no-paint-floor`` trains on TinyRenderer's exact frames, the
floor of every run from before painting was the default. Either is recorded in
``policy_meta.json``'s and ``config.json``'s ``env_overrides`` (``paint_floor``).

``--model-dir DIR`` gives the training env and its evaluations the perception models of
``DIR`` (trained with ``python -m perception.train`` for the target of ``--set
target_colour_rgb=R,G,B``); ``--set target_choices=...`` draws the target per episode
(``envs.EnvConfig.target_choices``, appearance randomisation). Both are recorded in
``policy_meta.json``'s ``env_overrides``; the models are loaded and checked against the
target before training starts, and a ``--resume`` needs the checkpoint's ``--model-dir``.

Algorithms (``--algo``, default ``ppo``), in both modes, with ``--prior heuristic`` too (the
residual is applied on the env side); ``--init heuristic`` is PPO's only.

- ``ppo`` (:data:`PPO_HYPERPARAMETERS`): ``MlpPolicy`` with separate policy and value
  networks of two hidden layers of 64 units (tanh), learning rate 3e-4, 10 epochs per
  rollout, 4 minibatches per epoch (``batch_size = n_steps * num_envs / 4``), gamma 0.99,
  GAE lambda 0.95, clip range 0.2, no entropy bonus, value coefficient 0.5, gradient norm
  clip 0.5. The rollout length per env ``n_steps`` is at most 256 and chosen by
  :func:`rollout_size` so that the budget splits into whole rollouts with little overshoot
  (a tiny budget still gets one rollout that fits it).
- ``sac`` (:data:`SAC_HYPERPARAMETERS`): ``MlpPolicy`` with an actor and two critics of two
  hidden layers of 64 units (ReLU), learning rate 3e-4, a replay buffer of 100,000
  transitions (``--buffer-size``; about 400 bytes each, K times that with ``--frame-stack
  K``: ~40 MB, ~180 MB with 4 frames, in memory and in each saved buffer),
  ``--learning-starts`` 1000 timesteps of uniform random actions first, then
  ``--gradient-steps`` 1 gradient step (batch 256) after every VecEnv step (one transition
  per stream: 6 with ``--n-envs 2`` in shared mode; a gradient step, ~10 ms on one core, is
  a fraction of such a VecEnv step, so the env still dominates), gamma 0.99, tau 0.005, an
  automatically tuned entropy coefficient. Under ``--prior heuristic`` SAC's random start
  and entropy bonus perturb the heuristic by up to ``--residual-scale`` at first (PPO starts
  from the heuristic's own actions).

The SAC flags with ``--algo ppo`` and ``--init heuristic`` with ``--algo sac`` are usage
errors. Episodes end by truncation at ``max_cycles``; both algorithms bootstrap the value of
the last observation there. Torch runs one thread (``torch.set_num_threads(1)``).

``--normalize obs`` (or ``obs+reward``) trains under SB3's ``VecNormalize`` (running mean and
variance of the observations, clipped at 10; of the discounted returns too with
``obs+reward``). Its statistics are saved beside the model and each checkpoint
(``X_vecnormalize.npz`` beside ``X.zip``: SB3's ``VecNormalize`` statistics as arrays,
``agents.vecnormalize``), recorded in ``policy_meta.json``'s ``normalize`` and applied
frozen at every evaluation (the periodic ones and ``agents.evaluate``'s; rewards are never
normalised there).

``--frame-stack K`` (default 1) gives the policy a short memory: its input is its stream's
last ``K`` observations side by side (SB3's ``VecFrameStack``, oldest first, zeros before
an episode's first; ``--normalize`` then normalises that stacked input), recorded in
``policy_meta.json``'s ``frame_stack``; ``agents.learned.LearnedPolicy`` keeps the same
history at evaluation.

``--tensorboard DIR`` writes TensorBoard events to ``DIR/<ALGO>_<k>`` (as SB3's
``tensorboard_log=DIR``), ``--tensorboard`` alone to ``OUT/logs``; both need the optional
extra (``pip install -e ".[tensorboard]"``).

Seeds: the training env copy ``k`` is first reset with ``--seed + k``; later resets continue
each copy's generator. Evaluation episode ``e`` uses seed ``900000 + e``
(:data:`EVAL_SEED_BASE`), a range training never uses (``--seed + n_envs`` must stay below).
A resumed run seeds its env copies again from ``--seed``: pass a new ``--seed`` to see
other layouts.

Outputs in ``--out``:

- ``config.json``: every argument, the exact command line, the derived rollout sizes, the
  hyper-parameters, the env overrides and the installed versions of the learning,
  simulation and perception libraries (``common.versions.VERSIONED``);
- ``eval_log.csv``: the learning curve, one row per evaluation: ``timesteps``, ``mean_V``
  (mean voting confidence V over all evaluation steps), ``team_accuracy`` (fraction of the
  steps where some robot sees the target, ground-truth visible fraction > 0, in which the
  team decision is on the target), ``mean_reward`` (mean team reward per step: in every
  reward mode the team's, under ``contribution`` the sum of the robots' shares), then
  ``mean_return`` (mean episode return) and ``episodes``; the figures are
  ``agents.metrics``'s, as ``agents.evaluate`` reports them. Evaluations run (deterministic
  actions, a separate env) at the starting timestep, every ``--eval-every`` timesteps
  (0: none in between) and at the end; ``--eval-episodes 0`` turns them off;
- ``checkpoints/model_<timesteps>_steps.zip`` every ``--checkpoint-every`` timesteps
  (0: none), with a ``policy_meta.json`` beside them.

  Periodic evaluations and checkpoints happen at the first rollout boundary at or after
  each multiple (PPO updates the policy only there; SAC after every VecEnv step), so
  ``<timesteps>`` is a multiple of the rollout size ``n_steps * num_envs`` (SAC:
  ``num_envs``) and the policy has been trained on all of them;
- ``model.zip`` and ``policy_meta.json`` (with the algorithm): the final policy (load it
  with :func:`agents.learned.load_learned_policy`), and beside it and each checkpoint
  ``*_vecnormalize.npz`` under ``--normalize``; SAC's replay buffer as
  ``model_replay_buffer.pkl`` and beside the latest checkpoint only;
- ``logs/progress.csv`` (SB3's training statistics; TensorBoard events there too with
  ``--tensorboard`` without DIR) and ``train_summary.json`` (timings and throughput).

``--resume PATH.zip`` loads a checkpoint (or a model.zip) and trains ``--timesteps`` more
timesteps, continuing its timestep count (``reset_num_timesteps=False``) and keeping its
``n_steps`` and ``batch_size``; SB3 always finishes the rollout it started, so every run
trains a whole number of rollouts (the budget is rounded up). The normalisation statistics
beside the checkpoint continue to be updated, and SAC continues with the replay buffer
beside it (the same ``--n-envs`` and ``--mode`` needed), or, when there is none (an older
checkpoint), with an empty one and a warning; ``config.json``'s ``replay_buffer`` says
which. The resumed run needs the checkpoint's ``--algo``, ``--mode``, ``--normalize``,
``--frame-stack``, floor (``--paint-floor`` or ``--no-paint-floor``), ``--prior``,
``--residual-scale`` and ``--prior-option`` values (read from its ``policy_meta.json``; a
difference is an error naming them; a ``policy_meta.json`` without ``paint_floor`` is of the
rendered floor, so ``--no-paint-floor``). Usage errors exit with status 2 and a message
naming the flag, the value and what is allowed.

The code lives in ``agents.training``: ``config`` (:class:`TrainConfig`, every option, checked
once when built), ``loop`` (:func:`train`), ``callbacks`` (the evaluations, ``eval_log.csv``
and the checkpoints) and ``cli`` (the parser and :func:`main`); this module is the command's
entry point and gathers their public names.

    >>> from agents.train import TrainConfig, train
    >>> result = train(TrainConfig(timesteps=2000, out="runs/tiny", scenario="clear"))
"""

from __future__ import annotations

import sys

from agents.training.callbacks import (
    EVAL_COLUMNS,
    EvalLog,
    Evaluator,
    eval_figures,
    evaluate_learned,
    evaluate_policy,
    make_periodic_callback,
    save_model,
)
from agents.training.cli import build_parser, config_from_namespace, main
from agents.training.config import (
    ALGOS,
    EVAL_SEED_BASE,
    INIT_MODES,
    MAX_N_ENVS,
    MAX_N_STEPS,
    MODES,
    N_MINIBATCHES,
    N_STEPS_MULTIPLE,
    NORMALIZATIONS,
    PPO_HYPERPARAMETERS,
    PRIOR_LOG_STD_INIT,
    SAC_HYPERPARAMETERS,
    TrainConfig,
    flag,
    rollout_size,
    streams_per_copy,
)
from agents.training.loop import TrainResult, make_training_env, normalize_env, train

__all__ = [
    "ALGOS",
    "EVAL_COLUMNS",
    "EVAL_SEED_BASE",
    "INIT_MODES",
    "MAX_N_ENVS",
    "MAX_N_STEPS",
    "MODES",
    "NORMALIZATIONS",
    "N_MINIBATCHES",
    "N_STEPS_MULTIPLE",
    "PPO_HYPERPARAMETERS",
    "PRIOR_LOG_STD_INIT",
    "SAC_HYPERPARAMETERS",
    "EvalLog",
    "Evaluator",
    "TrainConfig",
    "TrainResult",
    "build_parser",
    "config_from_namespace",
    "eval_figures",
    "evaluate_learned",
    "evaluate_policy",
    "flag",
    "main",
    "make_periodic_callback",
    "make_training_env",
    "normalize_env",
    "rollout_size",
    "save_model",
    "streams_per_copy",
    "train",
]


if __name__ == "__main__":
    sys.exit(main())
