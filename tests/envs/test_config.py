import dataclasses

import pytest

import envs
from envs.config import EnvConfig


def test_presets_exist_and_are_frozen():
    assert set(envs.SCENARIOS) == {
        "clear",
        "lookalikes",
        "occlusion",
        "illumination",
        "hard",
        "paper",
    }
    cfg = envs.make_config("hard")
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.max_cycles = 3  # type: ignore[misc]
    hard = envs.make_config("hard")
    assert hard.num_shape_twins > 0 and hard.num_colour_twins > 0 and hard.num_near_twins > 0
    assert hard.num_boxes + hard.num_pillars + hard.num_wall_segments > 0
    assert hard.light_mode == "per_camera"


def test_overrides_apply():
    cfg = envs.make_config("clear", max_cycles=7, image_width=64, image_height=48)
    assert (cfg.max_cycles, cfg.image_width, cfg.image_height) == (7, 64, 48)


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(max_cycles=0), "max_cycles"),
        (dict(image_width=0), "image_width"),
        (dict(image_height=-5), "image_height"),
        (dict(fov_deg=0.0), "fov_deg"),
        (dict(fov_deg=float("nan")), "fov_deg"),
        (dict(sigma=-0.1), "sigma"),
        (dict(blas_threads=-1), "blas_threads"),
        (dict(blas_threads=1.5), "blas_threads"),
        (dict(opencv_threads=-2), "opencv_threads"),
        (dict(num_boxes=-1), "num_boxes"),
        (dict(num_moving_lookalikes=2), "num_moving_lookalikes"),
        (dict(reward_mode="score"), "reward_mode"),
        (dict(research_on_loss=1), "research_on_loss"),
        (dict(reanchor_tracker="yes"), "reanchor_tracker"),
        (dict(light_mode="disco"), "light_mode"),
        (dict(camera_mount_forward_m=0.1), "camera_mount_forward_m"),
        (dict(max_cycles=2.5), "max_cycles"),
        (dict(target_colour_rgb=(2.0, 0.0, 0.0)), "target_colour_rgb"),
        (dict(clearance_penalty=-0.1), "clearance_penalty"),
        (dict(clearance_margin_m=0.0), "clearance_margin_m"),
    ],
)
def test_bad_values_name_field_and_value(kwargs, needle):
    with pytest.raises(ValueError) as err:
        EnvConfig(**kwargs)
    message = str(err.value)
    assert needle in message
    assert repr(next(iter(kwargs.values()))) in message or "got" in message


def test_unknown_scenario_and_option():
    with pytest.raises(ValueError, match="scenario must be one of"):
        envs.make_config("moon")
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['speed'\]"):
        envs.make_config("clear", speed=3)
    with pytest.raises(ValueError, match="scenario must be one of"):
        envs.parallel_env("moon")


def test_parse_settings_reads_json_tuples_and_strings():
    from envs.config import parse_settings

    assert parse_settings(
        ["num_boxes=5", "paint_floor=false", "light_mode=per_camera", "target_colour_rgb=0.1,0.3,1"]
    ) == {
        "num_boxes": 5,
        "paint_floor": False,
        "light_mode": "per_camera",
        "target_colour_rgb": (0.1, 0.3, 1.0),
    }
    assert parse_settings(["light_ambient_range=[0.3, 0.8]"]) == {"light_ambient_range": (0.3, 0.8)}
    with pytest.raises(ValueError, match="--set 'num_boxes' is given twice"):
        parse_settings(["num_boxes=1", "num_boxes=2"])
    with pytest.raises(ValueError, match=r"--opt must be NAME=VALUE .* got 'num_boxes'"):
        parse_settings(["num_boxes"], "--opt")
