"""agents.evaluate: CLI usage errors, the JSON / trace / plot / video outputs, evaluate()."""

import json

import cv2
import pytest

from agents.evaluate import EvaluationRun, evaluate, main, parse_policy_options
from agents.metrics import METRIC_KEYS
from common.versions import library_versions
from tests.agents.helpers import FORMAT1_PPO

TOP_KEYS = {
    "policy",
    "scenario",
    "fusion",
    "episodes",
    "seed",
    "max_cycles",
    "paint_floor",
    "per_episode",
    *METRIC_KEYS,
}
AGENTS = ("robot_0", "robot_1", "robot_2")


def _usage_error(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


def test_unknown_policy_exits_2_with_the_allowed_names(capsys):
    err = _usage_error(capsys, ["--policy", "nope", "--scenario", "clear"])
    assert "unknown policy 'nope'" in err
    assert "heuristic" in err and "random" in err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--policy", "random", "--scenario", "moon"], "invalid choice: 'moon'"),
        (
            ["--policy", "random", "--scenario", "clear", "--fusion", "magic"],
            "invalid choice: 'magic'",
        ),
        (
            ["--policy", "random", "--scenario", "clear", "--episodes", "0"],
            "--episodes must be >= 1",
        ),
        (["--policy", "random", "--scenario", "clear", "--max-cycles", "0"], "--max-cycles"),
        (["--policy", "scripted", "--scenario", "clear"], "scenario 'clear' has none"),
        (["--policy", "runs/x.zip", "--scenario", "clear"], "policy file runs/x.zip not found"),
    ],
)
def test_usage_errors_exit_2(capsys, argv, message):
    assert message in _usage_error(capsys, argv)


def test_unwritable_paths_exit_2(capsys, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    base = ["--policy", "static", "--scenario", "clear", "--max-cycles", "2", "--no-progress"]
    err = _usage_error(capsys, [*base, "--json", str(blocker / "out.json")])
    assert "--json" in err and "cannot create" in err
    err = _usage_error(capsys, [*base, "--plots", str(blocker)])
    assert "--plots" in err
    err = _usage_error(capsys, [*base, "--trace", str(tmp_path)])
    assert "--trace" in err and "directory" in err


def test_one_episode_writes_json_trace_and_plots(capsys, tmp_path):
    out, trace_path, plots = tmp_path / "m.json", tmp_path / "t.json", tmp_path / "plots"
    main(
        [
            "--policy",
            "scripted",
            "--scenario",
            "paper",
            "--episodes",
            "1",
            "--seed",
            "4",
            "--max-cycles",
            "10",
            "--json",
            str(out),
            "--trace",
            str(trace_path),
            "--plots",
            str(plots),
            "--no-progress",
        ]
    )
    assert "team_accuracy" in capsys.readouterr().out  # the summary table

    result = json.loads(out.read_text())
    assert TOP_KEYS <= set(result)
    # beside the figures, the installed versions of the libraries that move them
    assert result["versions"] == library_versions()
    assert (result["policy"], result["scenario"], result["fusion"]) == (
        "scripted",
        "paper",
        "adaptive",
    )
    assert result["episodes"] == 1 and result["seed"] == 4 and result["steps"] == 10
    assert len(result["per_episode"]) == 1
    assert result["per_episode"][0]["env_seed"] == 4
    assert set(METRIC_KEYS) <= set(result["per_episode"][0])

    trace = json.loads(trace_path.read_text())
    for key in ("V", "flag", "omega", "voting_weights", "feature_weights", "visible_fraction"):
        assert key in trace
    assert len(trace["V"]) == len(trace["flag"]) == len(trace["omega"]) == 10
    for j, agent in enumerate(AGENTS):
        assert len(trace["voting_weights"][agent]) == 10
        assert len(trace["visible_fraction"][agent]) == 10
        assert set(trace["feature_weights"][agent]) == {"hog", "hs"}
        assert all(len(v) == 10 for v in trace["feature_weights"][agent].values())
        # Effective voting weight: 0 whenever the robot is outside Omega.
        for t in range(10):
            if not trace["omega"][t][j]:
                assert trace["voting_weights"][agent][t] == 0.0

    for name in ("voting_weights.png", "feature_weights.png", "confidence.png"):
        data = (plots / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000


def test_evaluate_seeds_episodes_and_is_deterministic():
    kwargs = dict(max_cycles=4, fusion="fixed")
    a = evaluate("random", "clear", episodes=2, seed=11, **kwargs)
    b = evaluate("random", "clear", episodes=2, seed=11, **kwargs)
    assert a == b
    assert a["fusion"] == "fixed" and a["steps"] == 8
    assert [r["env_seed"] for r in a["per_episode"]] == [11, 12]
    assert [r["policy_seed"] for r in a["per_episode"]] == [11, 12]
    assert a["collisions"] == sum(r["collisions"] for r in a["per_episode"])
    json.dumps(a, allow_nan=False)  # JSON-ready: undefined figures are None, not NaN


def test_evaluate_rejects_bad_arguments():
    with pytest.raises(ValueError, match="episodes"):
        evaluate("random", "clear", episodes=0)
    with pytest.raises(ValueError, match="fusion"):
        evaluate("random", "clear", fusion="magic")
    with pytest.raises(ValueError, match="scenario"):
        evaluate("random", "nowhere")


def test_video_of_the_first_episode(tmp_path):
    video = tmp_path / "ep.mp4"
    evaluate("static", "clear", episodes=1, seed=0, max_cycles=3, video_path=video)
    capture = cv2.VideoCapture(str(video))
    try:
        frames = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        ok, frame = capture.read()
    finally:
        capture.release()
    assert ok and frame.ndim == 3
    assert frames == 4  # the reset frame and one per step


def test_policy_options_are_parsed_as_json_or_kept_as_strings():
    options = ["standoff_m=0.7", "memory_steps=5", "flag=true", "label=abc", 'quoted="1"', "z="]
    assert parse_policy_options(options) == {
        "standoff_m": 0.7,
        "memory_steps": 5,
        "flag": True,
        "label": "abc",
        "quoted": "1",
        "z": "",
    }
    assert parse_policy_options([]) == {}
    for bad in ("standoff_m", "=1", "1a=2", "a-b=3"):
        with pytest.raises(ValueError, match=r"NAME=VALUE .* got '"):
            parse_policy_options([bad])
    with pytest.raises(ValueError, match="'a' is given twice"):
        parse_policy_options(["a=1", "a=2"])


def test_policy_options_reach_the_policy_and_the_json(capsys, tmp_path):
    run = EvaluationRun.prepare(
        "heuristic",
        "clear",
        1,
        0,
        max_cycles=2,
        progress=False,
        policy_kwargs={"standoff_m": 0.7, "memory_steps": 3},
    )
    assert (run.policy.standoff_m, run.policy.memory_steps) == (0.7, 3)
    run.env.close()
    base = [
        "--policy",
        "heuristic",
        "--scenario",
        "clear",
        "--max-cycles",
        "6",
        "--seed",
        "3",
        "--no-progress",
    ]
    # the default value given as an option changes nothing but the record of it
    plain = main([*base, "--json", str(tmp_path / "a.json")])
    same = main([*base, "--policy-option", "standoff_m=1.2", "--json", str(tmp_path / "b.json")])
    assert same.pop("policy_options") == {"standoff_m": 1.2}
    assert same == plain and "policy_options" not in plain
    assert json.loads((tmp_path / "b.json").read_text())["policy_options"] == {"standoff_m": 1.2}


@pytest.mark.parametrize(
    "policy, option, message",
    [
        ("heuristic", "foo=1", "--policy-option: policy options ['foo'] do not fit 'heuristic'"),
        ("heuristic", "standoff_m=-1", "standoff_m must be a number in (0, inf], got -1"),
        ("heuristic", "standoff_m", "--policy-option must be NAME=VALUE"),
        ("random", "seed=1", "policy options ['seed'] do not fit 'random'"),
    ],
)
def test_bad_policy_options_exit_2(capsys, policy, option, message):
    argv = [
        "--policy",
        policy,
        "--scenario",
        "clear",
        "--max-cycles",
        "2",
        "--policy-option",
        option,
    ]
    assert message in _usage_error(capsys, argv)


@pytest.mark.parametrize(
    ("flags", "painted"), [([], True), (["--paint-floor"], True), (["--no-paint-floor"], False)]
)
def test_the_floor_flags_reach_the_env_and_the_json(tmp_path, flags, painted, monkeypatch):
    built = []
    prepare = EvaluationRun.prepare.__func__

    def spy(cls, *args, **kwargs):  # the env the run steps
        run = prepare(cls, *args, **kwargs)
        built.append((run.config.paint_floor, run.env.world.floor.enabled))
        return run

    monkeypatch.setattr(EvaluationRun, "prepare", classmethod(spy))
    out = tmp_path / "m.json"
    argv = ["--policy", "heuristic", "--scenario", "clear", "--max-cycles", "2", "--no-progress"]
    result = main([*argv, *flags, "--json", str(out)])
    assert built == [(painted, painted)]
    assert result["paint_floor"] is painted
    assert json.loads(out.read_text())["paint_floor"] is painted


def test_a_learned_policy_runs_on_the_floor_asked_for_not_its_training_one():
    # The format-1 archive was trained on the rendered floor (none recorded: read as False);
    # as its reward_mode, its env_overrides are not applied: the evaluation has the env
    # asked for.
    for overrides, painted in (({}, True), ({"paint_floor": False}, False)):
        run = EvaluationRun.prepare(
            str(FORMAT1_PPO), "hard", progress=False, env_overrides=overrides
        )
        try:
            assert run.policy.meta["env_overrides"]["paint_floor"] is False
            assert run.policy.meta["env_overrides"]["reward_mode"] != run.config.reward_mode
            assert run.config.paint_floor is painted and run.env.world.floor.enabled is painted
        finally:
            run.env.close()


# ------------------------------------------------------------------ target and models
BLUE = (0.1, 0.3, 0.85)
SHORT = ["--policy", "heuristic", "--scenario", "clear", "--max-cycles", "2", "--no-progress"]


def test_a_target_colour_and_its_models_reach_the_env_and_the_json(tmp_path, monkeypatch):
    from tests.envs.helpers import relabelled_models

    models = relabelled_models(tmp_path / "blue", BLUE)
    targets = []
    run_episode = EvaluationRun._run_episode

    def spy(self, *args, **kwargs):
        out = run_episode(self, *args, **kwargs)
        targets.append((self.env.layout.target.rgb, self.env.sensed.measurements is not None))
        return out

    monkeypatch.setattr(EvaluationRun, "_run_episode", spy)
    argv = [*SHORT, "--set", "target_colour_rgb=0.1,0.3,0.85", "--model-dir", models]
    result = main([*argv, "--json", str(tmp_path / "m.json")])
    assert targets == [(BLUE, True)]
    assert result["target_colour_rgb"] == list(BLUE) and result["model_dir"] == models
    plain = main([*SHORT, "--json", str(tmp_path / "plain.json")])
    assert set(plain) == TOP_KEYS  # the defaults add nothing to the JSON


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (
            ["--set", "target_colour_rgb=0.1,0.3,0.85"],
            "python -m perception.train --scenario hard --set target_colour_rgb=0.1,0.3,0.85",
        ),
        (["--set", "fusion_mode=hog"], "--set fusion_mode: use --fusion (a flag of its own)"),
        (["--set", "model_dir=x"], "--set model_dir: use --model-dir"),
        (["--set", "colour=red"], "an EnvConfig field"),
    ],
)
def test_a_target_without_its_models_and_flagged_fields_are_usage_errors(capsys, extra, message):
    assert message in _usage_error(capsys, [*SHORT, *extra])
