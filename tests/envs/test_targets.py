"""The target as a scene setting: look-alikes derived from its colour, models checked against
it at construction, and the per-episode draw of ``target_choices``."""

from __future__ import annotations

import json
import shlex
import warnings

import numpy as np
import pytest
from gymnasium.utils import seeding

import envs
from envs.config import EnvConfig, parse_settings
from envs.layout import SHAPE_TWIN_PALETTE, hue_distance_deg, random_layout, shape_twin_colours
from envs.scenarios import paper_layout
from envs.targets import check_models, suggested_model_dir, train_command
from perception.models import load_models
from perception.target import DEFAULT_TARGET_RGB
from tests.envs.helpers import relabelled_models

RED = DEFAULT_TARGET_RGB
BLUE = (0.1, 0.3, 0.85)
BLUE_PALETTE, GREEN_PALETTE, YELLOW_PALETTE, PURPLE, CYAN, WHITE, RED_PALETTE = SHAPE_TWIN_PALETTE


# ------------------------------------------------------------------------ look-alikes
def test_the_red_targets_shape_twins_keep_their_colours():
    # the palette without its red: blue, green, yellow, purple, cyan, white, as always
    assert shape_twin_colours(EnvConfig()) == SHAPE_TWIN_PALETTE[:6]


@pytest.mark.parametrize(
    ("rgb", "expected"),
    [
        # hues: blue 224; palette blue 229 (5 off), cyan 185 (39 < 2 x 22 off): out
        (BLUE, (GREEN_PALETTE, YELLOW_PALETTE, PURPLE, WHITE, RED_PALETTE)),
        # green 135: palette green 131 out; cyan 185 is 50 >= 44 away: in
        ((0.1, 0.7, 0.25), (BLUE_PALETTE, YELLOW_PALETTE, PURPLE, CYAN, WHITE, RED_PALETTE)),
        # yellow 52.5: palette yellow 56 out; red 1.6 is 51 away: in
        ((0.9, 0.8, 0.1), (BLUE_PALETTE, GREEN_PALETTE, PURPLE, CYAN, WHITE, RED_PALETTE)),
    ],
)
def test_shape_twins_take_the_palette_colours_far_from_the_targets_hue(rgb, expected):
    cfg = EnvConfig(target_colour_rgb=rgb)
    colours = shape_twin_colours(cfg)
    assert colours == expected
    chromatic = [c for c in colours if c != WHITE]
    assert all(hue_distance_deg(c, rgb) >= 2 * cfg.near_twin_hue_offset_deg for c in chromatic)


def test_a_wider_near_twin_offset_keeps_shape_twins_further_away():
    # 2 x 30 = 60 degrees: yellow (54 from red) is out
    colours = shape_twin_colours(EnvConfig(near_twin_hue_offset_deg=30.0))
    assert colours == (BLUE_PALETTE, GREEN_PALETTE, PURPLE, CYAN, WHITE)


def test_hue_distance_by_hand():
    assert hue_distance_deg(RED, RED) == 0.0
    assert hue_distance_deg((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)) == pytest.approx(120.0)
    assert hue_distance_deg((1.0, 0.0, 0.1), (1.0, 0.1, 0.0)) == pytest.approx(12.0)  # across 0


@pytest.mark.parametrize("scenario", ["hard", "paper"])
def test_every_look_alike_family_derives_from_the_target(scenario):
    cfg = envs.make_config(scenario, target_colour_rgb=BLUE)
    rng = np.random.default_rng(3)
    layout = paper_layout(cfg) if scenario == "paper" else random_layout(cfg, rng)
    assert layout.target.rgb == BLUE
    kinds = {o.kind for o in layout.objects}
    assert {"shape_twin", "colour_twin", "near_twin"} <= kinds
    twins = shape_twin_colours(cfg)
    for o in layout.objects:
        if o.kind == "colour_twin":
            assert o.rgb == BLUE and o.shape != "car"
        elif o.kind == "near_twin":
            assert o.shape == "car"
            assert hue_distance_deg(o.rgb, BLUE) == pytest.approx(cfg.near_twin_hue_offset_deg)
        elif o.kind == "shape_twin":
            assert o.shape == "car" and o.rgb == twins[int(o.name.rsplit("_", 1)[1]) % len(twins)]
            assert o.rgb != BLUE_PALETTE  # the palette's blue is the blue target's twin no more


# ------------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    ("rgb", "needle"),
    [
        ((0.5, 0.45, 0.4), "saturation 0.20"),  # a muted brown: no proposal would find it
        ((0.3, 0.05, 0.05), "value 0.30"),  # a dark red
        ((0.9, 0.1, True), "values in [0, 1]"),
    ],
)
def test_a_target_colour_proposals_cannot_find_is_refused(rgb, needle):
    with pytest.raises(ValueError, match="target_colour_rgb must be") as err:
        EnvConfig(target_colour_rgb=rgb)
    assert needle in str(err.value)


def test_target_choices_are_validated_and_normalised():
    # JSON (parse_settings) gives lists; they become tuples
    settings = parse_settings(
        ['target_choices=[[[0.1, 0.3, 0.85], "dir_b"], [[0.85, 0.12, 0.1], null]]']
    )
    cfg = EnvConfig(**settings)
    assert cfg.target_choices == ((BLUE, "dir_b"), (RED, None))
    bad = [
        ("blue", "a sequence of (target_colour_rgb, model_dir) pairs"),
        (((BLUE,),), "entry 0 is"),
        (((BLUE, 3),), "entry 0 has model_dir 3"),
        ((((0.5, 0.45, 0.4), None),), "target_choices[0] colour must be a saturated"),
        (((BLUE, "a"), (BLUE, "b")), "has the colour (0.1, 0.3, 0.85) twice (entry 1)"),
        (((BLUE, None),) * 17, "at most 16 pairs, got 17"),
    ]
    for value, needle in bad:
        with pytest.raises(ValueError, match="target_choices") as err:
            EnvConfig(target_choices=value)
        assert needle in str(err.value), (needle, str(err.value))
    with pytest.raises(ValueError, match="leave target_colour_rgb and model_dir at their"):
        EnvConfig(target_choices=((BLUE, None),), model_dir="x")
    with pytest.raises(ValueError, match="got target_colour_rgb=\\(0.1, 0.3, 0.85\\)"):
        EnvConfig(target_choices=((BLUE, None),), target_colour_rgb=BLUE)
    with pytest.raises(ValueError, match="allow_model_mismatch must be a bool"):
        EnvConfig(allow_model_mismatch="yes")


# --------------------------------------------------------------------- model checks
def test_a_blue_target_with_the_red_models_is_refused_naming_both_and_the_command():
    with pytest.raises(ValueError) as err:
        envs.parallel_env("hard", target_colour_rgb=BLUE)
    message = str(err.value)
    assert "the shipped perception models" in message and "model_dir=None" in message
    assert "were trained for target_colour_rgb=(0.85, 0.12, 0.1) on 128 x 96 images" in message
    assert "the env asks for target_colour_rgb=(0.1, 0.3, 0.85)" in message
    command = message.split("\n")[1].strip()
    out = "runs/perception/target_1a4cd9"  # round(255 * (0.1, 0.3, 0.85)) = 26, 76, 217
    assert command == train_command(BLUE, (128, 96), out)
    tokens = shlex.split(command)
    assert tokens[:5] == ["python", "-m", "perception.train", "--scenario", "hard"]
    assert tokens[5:7] == ["--set", "target_colour_rgb=0.1,0.3,0.85"]
    assert parse_settings([tokens[6]]) == {"target_colour_rgb": BLUE}  # reads back exactly
    assert tokens[-2:] == ["--out", out] and f"model_dir={out!r}" in message
    assert "allow_model_mismatch=True" in message


def test_an_image_size_the_models_were_not_trained_on_is_refused():
    with pytest.raises(ValueError, match="the env asks for 64 x 48 images") as err:
        envs.parallel_env("clear", image_width=64, image_height=48)
    assert "the target's look at another resolution" in str(err.value)
    assert "--set image_width=64 --set image_height=48" in str(err.value)
    assert suggested_model_dir(RED, (64, 48)) == "runs/perception/target_d91f1a_64x48"
    assert "--set target_colour_rgb" not in str(err.value)  # the colour is right


def test_the_override_warns_and_builds_the_env():
    with pytest.warns(UserWarning, match="allow_model_mismatch=True: these are used"):
        env = envs.parallel_env("clear", target_colour_rgb=BLUE, allow_model_mismatch=True)
    env.reset(seed=0)
    assert env.layout.target.rgb == BLUE
    env.close()


def test_models_trained_for_the_target_are_taken(tmp_path):
    blue_dir = relabelled_models(tmp_path / "blue", BLUE)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = envs.parallel_env("clear", target_colour_rgb=BLUE, model_dir=blue_dir, max_cycles=2)
    perception = env._sensing.perception[0]
    assert perception.hs_model.target.rgb == BLUE
    assert perception.hue_offset == 74 and perception.proposals.config.hue_centre == 112
    env.close()
    # and for the red target they are the wrong ones
    with pytest.raises(ValueError, match=f"model_dir={blue_dir!r} were trained for"):
        check_models(load_models(blue_dir), RED, EnvConfig(), blue_dir)


# --------------------------------------------------------------- appearance randomisation
def _placed(layout):
    """What a layout placed where, in which colour (paths compare by identity)."""
    objects = [(o.name, o.shape, o.rgb, o.size, o.x, o.y, o.yaw) for o in layout.objects]
    return objects, layout.robot_starts, layout.lights


def test_target_choices_draw_the_colour_and_its_models_per_episode(tmp_path):
    blue_dir = relabelled_models(tmp_path / "blue", BLUE)
    choices = ((RED, None), (BLUE, blue_dir))
    env = envs.parallel_env("hard", target_choices=choices, max_cycles=2)
    drawn = []
    for seed in range(8):
        env.reset(seed=seed)
        # the first number of the episode's generator picks the entry, the layout follows
        rng, _ = seeding.np_random(seed)
        index = int(rng.integers(2))
        rgb, model_dir = choices[index]
        cfg = envs.make_config("hard", target_colour_rgb=rgb, model_dir=model_dir, max_cycles=2)
        expected = random_layout(cfg, rng, 3)
        assert _placed(env.layout) == _placed(expected)
        for perception in env._sensing.perception:
            assert perception.hs_model is load_models(model_dir)[1]
        drawn.append(index)
    assert set(drawn) == {0, 1}  # both colours occur in 8 episodes
    env.close()


def test_a_choice_with_the_wrong_models_is_refused_naming_its_entry():
    with pytest.raises(ValueError, match=r"^target_choices\[1\]: the shipped perception models"):
        envs.parallel_env("clear", target_choices=((RED, None), (BLUE, None)))
    with pytest.raises(FileNotFoundError, match=r"^target_choices\[0\]: model file not found"):
        envs.parallel_env("clear", target_choices=((BLUE, "/nonexistent/models"),))


def test_without_choices_the_generator_draws_only_the_layout():
    env = envs.parallel_env("hard", max_cycles=2)
    env.reset(seed=11)
    expected = random_layout(envs.make_config("hard", max_cycles=2), seeding.np_random(11)[0], 3)
    assert _placed(env.layout) == _placed(expected)
    env.close()


SHIPPED_TARGETS = {"blue": BLUE, "green": (0.1, 0.7, 0.25), "magenta": (0.9, 0.1, 0.6)}


@pytest.mark.parametrize("name", sorted(SHIPPED_TARGETS))
def test_the_shipped_target_models_are_small_and_for_their_colour(name):
    from perception.models import TARGET_MODEL_DIR

    directory = TARGET_MODEL_DIR / name
    assert all((directory / f).stat().st_size < 1_000_000 for f in ("hog.npz", "hs.npz"))
    hog, hs = load_models(directory)
    rgb = SHIPPED_TARGETS[name]
    assert hog.target.rgb == hs.target.rgb == rgb and hs.target.image_size == (128, 96)
    recorded = json.loads(hs.target.trained_with)
    assert recorded["settings"] == {"target_colour_rgb": list(rgb)}
    assert (recorded["scenes"], recorded["views"], recorded["landmarks"]) == (150, 20, 150)
    # the env takes them for that colour, and only for it
    envs.parallel_env("clear", target_colour_rgb=rgb, model_dir=str(directory)).close()
    with pytest.raises(ValueError, match="were trained for"):
        envs.parallel_env("clear", model_dir=str(directory))


def test_the_shipped_target_directories_are_those_listed():
    from perception.models import TARGET_MODEL_DIR

    assert sorted(p.name for p in TARGET_MODEL_DIR.iterdir()) == sorted(SHIPPED_TARGETS)
