"""perception.train for any scene: its scenario and settings, the target its models record,
and perception.evaluate's checks of models against the scenes it renders."""

from __future__ import annotations

import json

import pytest

import envs
from perception import evaluate, train
from perception.classifier import LinearScoreModel
from perception.models import DEFAULT_MODEL_DIR
from tests.envs.helpers import relabelled_models

BLUE = (0.1, 0.3, 0.85)
BLUE_SET = ["--set", "target_colour_rgb=0.1,0.3,0.85"]
TINY = ["--scenes", "6", "--views", "3", "--validation-scenes", "2", "--landmarks", "20"]


def test_the_scene_settings_become_the_models_target(tmp_path):
    args = train.parse_args([*BLUE_SET, "--set", "num_boxes=1", "--out", str(tmp_path)])
    assert args.scenario == "hard" and args.settings == {
        "target_colour_rgb": BLUE,
        "num_boxes": 1,
    }
    assert args.target.rgb == BLUE and args.target.image_size == (128, 96)
    recorded = json.loads(args.target.trained_with)
    assert recorded["scenario"] == "hard" and recorded["settings"]["num_boxes"] == 1
    assert recorded["scenes"] == 300 and recorded["views"] == 20 and recorded["seed"] == 0


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (BLUE_SET, "is the shipped models' directory"),  # (the default --out)
        ([*BLUE_SET, "--out", str(DEFAULT_MODEL_DIR)], "to a directory of your own: --out DIR"),
        (["--set", "image_width=64"], "on 64 x 96 images to a directory of your own"),
        (["--scenario", "clear"], "--scenario clear has no random scenes with look-alikes"),
        (["--scenario", "paper"], "(layout 'paper'"),
        (["--set", "num_near_twins=0"], "'num_near_twins': 0"),
        (["--set", "target_choices=[[[0.1,0.3,0.85],null]]"], "models are trained for one"),
        (["--set", "colour=1"], "an EnvConfig field"),
        (["--set", "target_colour_rgb=0.5,0.45,0.4"], "saturation 0.20"),
    ],
)
def test_scenes_perception_cannot_be_trained_in_are_usage_errors(argv, needle, capsys):
    with pytest.raises(SystemExit) as exit_info:
        train.parse_args(argv)
    assert exit_info.value.code == 2
    assert needle in capsys.readouterr().err


def test_models_trained_for_a_blue_target_record_it_and_the_env_takes_them(tmp_path):
    out = tmp_path / "blue"
    report = train.main([*BLUE_SET, *TINY, "--out", str(out)])
    assert report["target_colour_rgb"] == list(BLUE) and report["out"] == str(out)
    hog = LinearScoreModel.load(out / "hog.npz", feature="hog")
    hs = LinearScoreModel.load(out / "hs.npz", feature="hs")
    for model in (hog, hs):
        assert model.target.rgb == BLUE and model.target.image_size == (128, 96)
        assert json.loads(model.target.trained_with)["settings"] == {
            "target_colour_rgb": list(BLUE)
        }
    assert hs.feature_params["hue_offset"] == 74.0  # (6 - 112) mod 180: bin 0 on blue's hue
    env = envs.parallel_env("clear", target_colour_rgb=BLUE, model_dir=str(out), max_cycles=1)
    env.reset(seed=0)
    env.close()
    with pytest.raises(ValueError, match="were trained for target_colour_rgb=\\(0.1, 0.3, 0.85\\)"):
        envs.parallel_env("clear", model_dir=str(out))  # the red target
    # the same arguments give the same files
    again = tmp_path / "again"
    train.main([*BLUE_SET, *TINY, "--out", str(again)])
    for name in ("hog.npz", "hs.npz"):
        assert (again / name).read_bytes() == (out / name).read_bytes()


def test_evaluate_checks_the_models_against_its_scenes(tmp_path, capsys):
    blue = relabelled_models(tmp_path / "blue", BLUE)
    json_path = str(tmp_path / "p.json")
    args = evaluate.parse_args(["--json", json_path, "--model-dir", blue, *BLUE_SET])
    assert args.loaded[1].target.rgb == BLUE and args.config.target_colour_rgb == BLUE
    assert args.scenario == "hard" and args.settings == {"target_colour_rgb": BLUE}
    same = evaluate.parse_args(["--json", json_path, "--models", blue, *BLUE_SET])
    assert str(same.models) == blue  # --models is the old name of --model-dir
    for argv, needle in (
        (["--model-dir", blue], "Train models for it with"),  # blue models, red scenes
        (BLUE_SET, "the shipped perception models"),  # red models, blue scenes
        (["--set", "paint_floor=false"], "use --paint-floor or --no-paint-floor"),
        (["--scenario", "paper"], "invalid choice: 'paper'"),
    ):
        with pytest.raises(SystemExit):
            evaluate.parse_args(["--json", json_path, *argv])
        assert needle in capsys.readouterr().err, argv
    allowed = ["--model-dir", blue, "--set", "allow_model_mismatch=true"]
    with pytest.warns(UserWarning, match="these are used"):
        assert evaluate.parse_args(["--json", json_path, *allowed]).config.allow_model_mismatch


def test_the_proposal_report_centres_the_sectors_on_the_given_hue(monkeypatch):
    import perception.proposals

    seen = []

    def spy(config=None):
        seen.append(config.hue_centre)
        raise RuntimeError("stop")

    monkeypatch.setattr(perception.proposals, "ProposalExtractor", spy)
    with pytest.raises(RuntimeError, match="stop"):
        evaluate.proposal_report(1, 1, 0, settings={"target_colour_rgb": BLUE}, hue_centre=112)
    assert seen == [112]
