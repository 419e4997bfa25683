"""--variant: scene variants across the training copies (domain randomisation). Copy k is
built with the run's settings updated by variant k mod their number; every variant is
checked before anything starts, naming it; the evaluations stay on the run's own scene."""

import json
from pathlib import Path

import pytest

from agents.sb3_vec import MultiRobotVecEnv
from agents.training.cli import build_parser, config_from_namespace
from agents.training.config import TrainConfig
from agents.training.loop import train

CROWDED = {"num_boxes": 4, "num_pillars": 3}
DIM = {"light_ambient_range": (0.2, 0.5)}


def _copy_configs(venv):
    configs = venv.get_attr("config")  # (one per stream; the copy's 3 streams agree)
    return [configs[3 * k] for k in range(venv.n_copies)]


@pytest.mark.parametrize("subprocess", [False, True])
def test_copy_k_is_built_with_variant_k_mod_their_number(subprocess):
    venv = MultiRobotVecEnv(
        "clear",
        n_envs=5,
        seed=0,
        subprocess=subprocess,
        n_workers=2 if subprocess else None,
        max_cycles=5,
        variants=[{}, CROWDED, DIM],
    )
    try:
        got = _copy_configs(venv)
    finally:
        venv.close()
    base = got[0]
    assert (base.num_boxes, base.num_pillars, base.max_cycles) == (0, 0, 5)
    for k in (1, 4):
        assert (got[k].num_boxes, got[k].num_pillars) == (4, 3) and got[k].max_cycles == 5
        assert got[k].light_ambient_range == base.light_ambient_range
    assert got[2].light_ambient_range == (0.2, 0.5) and got[2].num_boxes == 0
    assert got[3] == base


def test_no_variants_build_every_copy_alike():
    venv = MultiRobotVecEnv("clear", n_envs=2, seed=0, subprocess=False, max_cycles=5)
    try:
        first, second = _copy_configs(venv)
    finally:
        venv.close()
    assert first == second


def test_the_flag_parses_pairs_and_none_and_records_them(tmp_path):
    ns = build_parser().parse_args(
        [
            "--timesteps",
            "9",
            "--out",
            str(tmp_path),
            "--n-envs",
            "2",
            "--variant",
            "none",
            "--variant",
            "num_boxes=4 light_ambient_range=0.2,0.5",
        ]
    )
    config = config_from_namespace(ns)
    assert [dict(v) for v in config.variants] == [
        {},
        {"num_boxes": 4, "light_ambient_range": (0.2, 0.5)},
    ]
    assert config.record()["variants"] == [{}, {"num_boxes": 4, "light_ambient_range": (0.2, 0.5)}]


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (
            {"variants": ({}, CROWDED, DIM)},
            r"at most --n-envs \(2\) of them .* got --mode shared and 3",
        ),
        ({"variants": ({"max_cycles": 9},)}, "--variant 1 max_cycles: use --max-cycles"),
        ({"variants": ({}, {"num_boxes": -1})}, "--variant 2: bad env settings: num_boxes"),
        (
            {"variants": ({}, {"target_colour_rgb": (0.1, 0.3, 0.85)})},
            "--variant 2: --model-dir / --set: ",
        ),
        ({"variants": ({},), "mode": "central"}, "--variant needs --mode shared"),
        (
            {"variants": ("num_boxes=4",)},
            "--variant 1 must be a mapping of EnvConfig fields, got str",
        ),
    ],
)
def test_every_variant_is_checked_naming_it(options, message, tmp_path):
    with pytest.raises(ValueError, match=message):
        TrainConfig(10, out=tmp_path, n_envs=2, **options)


def test_an_empty_variant_is_refused():
    from agents.training.env_settings import parse_variant

    with pytest.raises(ValueError, match="--variant needs NAME=VALUE pairs or 'none'"):
        parse_variant("  ")


def test_a_run_trains_on_the_variants_and_records_them(tmp_path):
    config = TrainConfig(
        24,
        out=tmp_path,
        scenario="clear",
        n_envs=2,
        max_cycles=4,
        eval_every=0,
        eval_episodes=0,
        checkpoint_every=0,
        variants=({}, CROWDED),
    )
    train(config, progress_bar=False, subprocess=False)
    meta = json.loads((Path(tmp_path) / "policy_meta.json").read_text())
    assert meta["train_variants"] == [{}, CROWDED]
    assert "num_boxes" not in meta["env_overrides"]  # (evaluated on the run's own scene)
