"""The env's target and the perception models trained for it.

The target's colour is a scene setting (``EnvConfig.target_colour_rgb``; the look-alikes'
colours derive from it, ``envs.layout``), and perception only recognises the target its
models were trained for: every model file records its target colour and image size
(``perception.target.TargetSpec``). :class:`TargetModels` loads the models of the config
and checks them against it when the env is built: a mismatch is a ``ValueError`` naming
both and the ``python -m perception.train`` command that trains matching models, unless
``allow_model_mismatch`` (then a warning).

With ``EnvConfig.target_choices`` (appearance randomisation) every pair (colour, model
directory) is loaded and checked the same way, and :meth:`TargetModels.draw` picks one per
episode from the env's seeded generator; without it nothing is drawn, so the episodes of a
single-target env use the generator exactly as before.
"""

from __future__ import annotations

import shlex
import warnings

import numpy as np

from envs.config import EnvConfig
from perception.classifier import LinearScoreModel
from perception.models import DEFAULT_MODEL_DIR, load_models
from perception.target import DEFAULT_IMAGE_SIZE, DEFAULT_TARGET_RGB

Models = tuple[LinearScoreModel, LinearScoreModel]

TRAIN_SIZES = ("--scenes", "150", "--views", "20", "--landmarks", "150")
"""The training set sizes of the suggested ``perception.train`` command: about a minute and
a half on one core, the recipe of the shipped target models (docs/TARGETS.md; the default
red models used 300 scenes, 20 views and 300 landmarks, about 2.5 minutes and files twice
the size)."""
TRAIN_SCENARIO = "hard"
"""The scene perception is trained in: the shipped models' (every look-alike kind)."""


def suggested_model_dir(rgb: tuple[float, float, float], image_size: tuple[int, int]) -> str:
    """Where the suggested command writes: ``runs/perception/target_<rrggbb>`` (plus
    ``_<W>x<H>`` for an image size other than the default)."""
    name = "target_" + "".join(f"{round(255 * v):02x}" for v in rgb)
    if tuple(image_size) != DEFAULT_IMAGE_SIZE:
        name += f"_{image_size[0]}x{image_size[1]}"
    return f"runs/perception/{name}"


def train_command(rgb: tuple[float, float, float], image_size: tuple[int, int], out: str) -> str:
    """The ``python -m perception.train`` command that trains models for a target of
    colour ``rgb`` on images of ``image_size`` into ``out`` (the ``--set`` values are the
    shortest text that reads back as the same floats)."""
    parts = ["python", "-m", "perception.train", "--scenario", TRAIN_SCENARIO]
    if tuple(rgb) != DEFAULT_TARGET_RGB:
        parts += ["--set", "target_colour_rgb=" + ",".join(repr(float(v)) for v in rgb)]
    if tuple(image_size) != DEFAULT_IMAGE_SIZE:
        parts += ["--set", f"image_width={image_size[0]}", "--set", f"image_height={image_size[1]}"]
    return shlex.join([*parts, *TRAIN_SIZES, "--out", out])


def _describe(model_dir: str | None) -> str:
    if model_dir is None:
        return f"the shipped perception models ({DEFAULT_MODEL_DIR}, model_dir=None)"
    return f"the perception models of model_dir={model_dir!r}"


def check_models(
    models: Models,
    rgb: tuple[float, float, float],
    cfg: EnvConfig,
    model_dir: str | None,
    where: str = "",
) -> None:
    """Raise unless ``models`` (of ``model_dir``) were trained for a target of colour
    ``rgb`` on the config's image size; with ``cfg.allow_model_mismatch`` warn instead.

    Raises:
        ValueError: naming both values, the training command and the override.
    """
    spec = models[1].target
    size = (cfg.image_width, cfg.image_height)
    differences = spec.differences(rgb, size)
    if not differences:
        return
    asked = []
    if "target_colour_rgb" in differences:
        asked.append(f"target_colour_rgb={tuple(float(v) for v in rgb)}")
    if "image_size" in differences:
        asked.append(f"{size[0]} x {size[1]} images (image_width, image_height)")
    out = suggested_model_dir(rgb, size)
    why = (
        "they would look for another target"
        if "target_colour_rgb" in differences
        else "they learnt the target's look at another resolution"
    )
    message = (
        f"{where}{_describe(model_dir)} were trained for "
        f"target_colour_rgb={spec.rgb} on {spec.image_size[0]} x {spec.image_size[1]} images, "
        f"but the env asks for {' and '.join(asked)}: {why}. "
        f"Train models for it with\n    {train_command(rgb, size, out)}\nand pass "
        f"model_dir={out!r} (--model-dir of agents.evaluate, agents.train and "
        "perception.evaluate)"
    )
    if not cfg.allow_model_mismatch:
        raise ValueError(message + ", or allow_model_mismatch=True to use these models anyway")
    warnings.warn(f"{message}; allow_model_mismatch=True: these are used", stacklevel=3)


class TargetModels:
    """The env's target(s) with their checked models.

    ``entries`` are the config's ``target_choices``, or its one
    ``(target_colour_rgb, model_dir)``; ``models[i]`` are entry ``i``'s ``(hog, hs)``.

    Raises:
        ValueError, FileNotFoundError: a model directory without valid models, or models
            trained for another target (:func:`check_models`); for a ``target_choices``
            entry the message starts with its index.
    """

    def __init__(self, cfg: EnvConfig) -> None:
        self.cfg = cfg
        self.randomised = bool(cfg.target_choices)
        self.entries = cfg.target_choices or ((cfg.target_colour_rgb, cfg.model_dir),)
        self.models: list[Models] = []
        for i, (rgb, model_dir) in enumerate(self.entries):
            where = f"target_choices[{i}]: " if self.randomised else ""
            try:
                models = load_models(model_dir)
            except (ValueError, FileNotFoundError) as err:
                if not self.randomised:
                    raise
                raise type(err)(f"{where}{err}") from None
            check_models(models, rgb, cfg, model_dir, where)
            self.models.append(models)

    def draw(self, rng: np.random.Generator) -> int:
        """The entry of the next episode: drawn uniformly from ``rng`` under
        ``target_choices``, else 0 (and nothing is drawn)."""
        return int(rng.integers(len(self.entries))) if self.randomised else 0

    def config(self, index: int) -> EnvConfig:
        """The config of an episode with entry ``index``: the env's own without
        ``target_choices``, else the env's with that colour and model directory."""
        if not self.randomised:
            return self.cfg
        rgb, model_dir = self.entries[index]
        return self.cfg.replace(target_choices=(), target_colour_rgb=rgb, model_dir=model_dir)
