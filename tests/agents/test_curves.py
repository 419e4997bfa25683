"""agents.curves: the plotted data equal the logs, groups equal hand-computed statistics."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from agents.curves import (
    curves_figure,
    group_curves,
    main,
    parse_hline,
    plot_curves,
    read_curve,
    series_style,
)

COLUMNS = ("timesteps", "mean_V", "team_accuracy", "mean_reward", "mean_return", "episodes")


def write_run(root, name, steps, v, acc, seconds=None, mode="shared", meta_mode=None):
    """A run directory: eval_log.csv (with wall_time_s if ``seconds``), config.json with
    ``mode`` (none if None) and policy_meta.json with ``meta_mode`` (none if None)."""
    run = root / name
    run.mkdir()
    header = list(COLUMNS) + (["wall_time_s"] if seconds is not None else [])
    lines = [",".join(header)]
    for k, t in enumerate(steps):
        row = [t, v[k], acc[k], 0.1, 20.0, 3] + ([seconds[k]] if seconds is not None else [])
        lines.append(",".join(str(x) for x in row))
    (run / "eval_log.csv").write_text("\n".join(lines) + "\n")
    if mode is not None:
        (run / "config.json").write_text(json.dumps({"args": {"mode": mode}}))
    if meta_mode is not None:
        (run / "policy_meta.json").write_text(json.dumps({"mode": meta_mode}))
    return run


def axes_by_label(fig):
    return {ax.get_label(): ax for ax in fig.axes}


def line(ax, label):
    (found,) = [ln for ln in ax.get_lines() if ln.get_label() == label]
    return np.asarray(found.get_xdata(), float), np.asarray(found.get_ydata(), float)


def test_lines_are_the_csv_values_and_hours_are_seconds_over_3600(tmp_path):
    steps, v, acc, secs = [0, 4800, 9600], [0.5, 0.625, 0.75], [0.8, 0.9, 0.95], [0, 1800, 5400]
    run = write_run(tmp_path, "a", steps, v, acc, secs)
    fig = curves_figure([read_curve(run, label="run a")])
    axes = axes_by_label(fig)
    assert set(axes) == {
        f"{m}/{x}" for m in ("mean_V", "team_accuracy") for x in ("robot_steps", "hours")
    }
    x, y = line(axes["mean_V/robot_steps"], "run a")
    assert x.tolist() == steps and y.tolist() == v
    x, y = line(axes["team_accuracy/hours"], "run a")
    assert x.tolist() == [0.0, 0.5, 1.5] and y.tolist() == acc
    assert axes["team_accuracy/robot_steps"].get_xlabel() == "robot steps"
    assert axes["team_accuracy/hours"].get_xlabel() == "wall-clock hours"


def test_every_run_of_a_crowded_figure_has_a_style_of_its_own(tmp_path):
    """Up to 10 runs: the default colours C0..C9 (solid); 11..20: 20 distinct colours; past
    20 the colours repeat with another line style, so no two runs look the same."""
    assert [series_style(k, 10) for k in (0, 9)] == [("C0", "-"), ("C9", "-")]
    runs = [
        write_run(tmp_path, f"r{k}", [0, 4800], [0.1, 0.2], [0.5, 0.6], [0, 60]) for k in range(23)
    ]
    fig = curves_figure([read_curve(r, label=f"run {k}") for k, r in enumerate(runs)])
    lines = axes_by_label(fig)["mean_V/robot_steps"].get_lines()
    looks = {(tuple(ln.get_color()), ln.get_linestyle()) for ln in lines}
    assert len(lines) == 23 and len(looks) == 23
    assert len({tuple(ln.get_color()) for ln in lines}) == 20


def test_robot_steps_follow_the_recorded_mode(tmp_path):
    steps, v, acc = [0, 100, 250], [0.1, 0.2, 0.3], [0.4, 0.5, 0.6]
    central = read_curve(write_run(tmp_path, "c", steps, v, acc, mode="central"))
    assert central.mode == "central" and central.robot_steps.tolist() == [0, 300, 750]
    # config.json wins over policy_meta.json; policy_meta.json alone is read too.
    both = read_curve(write_run(tmp_path, "b", steps, v, acc, mode="shared", meta_mode="central"))
    assert both.mode == "shared" and both.robot_steps.tolist() == steps
    meta = read_curve(write_run(tmp_path, "m", steps, v, acc, mode=None, meta_mode="central"))
    assert meta.mode == "central" and meta.robot_steps.tolist() == [0, 300, 750]
    with pytest.warns(UserWarning, match="taken as robot steps"):
        unknown = read_curve(write_run(tmp_path, "u", steps, v, acc, mode=None))
    assert unknown.mode is None and unknown.robot_steps.tolist() == steps
    assert unknown.label == "u"
    with pytest.raises(ValueError, match=r"mode must be one of \['shared', 'central'\], got 'x'"):
        read_curve(write_run(tmp_path, "x", steps, v, acc, mode="x"))


def test_rows_are_sorted_by_timesteps(tmp_path):
    run = write_run(tmp_path, "r", [200, 0, 100], [0.3, 0.1, 0.2], [0.6, 0.4, 0.5])
    curve = read_curve(run / "eval_log.csv")
    assert curve.robot_steps.tolist() == [0, 100, 200]
    assert curve.metrics["mean_V"].tolist() == [0.1, 0.2, 0.3]
    assert curve.label == "r"


def test_group_mean_and_band_on_equal_grids(tmp_path):
    steps = [0, 1000, 2000]
    vs = [[0.1, 0.2, 0.3], [0.3, 0.4, 0.5], [0.2, 0.9, 0.4]]
    secs = [[0, 3600, 7200], [0, 1800, 3600], [0, 5400, 10800]]
    runs = [write_run(tmp_path, f"s{k}", steps, vs[k], [0.9, 0.9, 0.9], secs[k]) for k in range(3)]
    group = group_curves("recipe", [read_curve(r) for r in runs])
    assert group.robot_steps.tolist() == steps
    np.testing.assert_allclose(group.mean["mean_V"], [0.2, 0.5, 0.4])
    np.testing.assert_allclose(group.low["mean_V"], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(group.high["mean_V"], [0.3, 0.9, 0.5])
    np.testing.assert_allclose(group.hours, [0.0, 1.0, 2.0])  # mean of 1, 0.5, 1.5 h ...
    fig = curves_figure([], [group])
    axes = axes_by_label(fig)
    x, y = line(axes["mean_V/robot_steps"], "recipe")
    assert x.tolist() == steps
    np.testing.assert_allclose(y, [0.2, 0.5, 0.4])
    x, _ = line(axes["mean_V/hours"], "recipe")
    np.testing.assert_allclose(x, [0.0, 1.0, 2.0])
    (band,) = axes["mean_V/robot_steps"].collections
    assert band.get_label() == "recipe: min-max of 3 runs"
    corners = {tuple(np.round(p, 9)) for p in band.get_paths()[0].vertices}
    for t, lo, hi in zip(steps, [0.1, 0.2, 0.3], [0.3, 0.9, 0.5], strict=True):
        assert (t, lo) in corners and (t, hi) in corners


def test_group_interpolates_on_the_union_of_grids_within_the_common_range(tmp_path):
    a = read_curve(write_run(tmp_path, "a", [0, 100, 200], [0.0, 1.0, 0.0], [0.5, 0.5, 0.5]))
    b = read_curve(write_run(tmp_path, "b", [0, 50, 150], [0.2, 0.4, 0.8], [0.5, 0.5, 0.5]))
    group = group_curves("g", [a, b])
    assert group.robot_steps.tolist() == [0, 50, 100, 150]  # 200 is past b's last step
    a_on = [0.0, 0.5, 1.0, 0.5]
    b_on = [0.2, 0.4, 0.6, 0.8]
    np.testing.assert_allclose(group.mean["mean_V"], (np.add(a_on, b_on)) / 2)
    np.testing.assert_allclose(group.low["mean_V"], np.minimum(a_on, b_on))
    np.testing.assert_allclose(group.high["mean_V"], np.maximum(a_on, b_on))
    assert group.hours is None
    c = read_curve(write_run(tmp_path, "c", [300, 400], [0.1, 0.2], [0.5, 0.5]))
    with pytest.raises(ValueError, match="--group 'g': the runs share no range"):
        group_curves("g", [a, c])


def test_hlines_sit_at_their_values_on_their_metrics(tmp_path):
    curve = read_curve(write_run(tmp_path, "a", [0, 10], [0.5, 0.6], [0.9, 0.95], [0, 60]))
    hlines = {"heuristic": {"V": 0.619, "acc": 0.934}, "both": 0.75, "v only": {"mean_V": 0.7}}
    axes = axes_by_label(curves_figure([curve], hlines=hlines))
    for x_name in ("robot_steps", "hours"):
        v_ax, acc_ax = axes[f"mean_V/{x_name}"], axes[f"team_accuracy/{x_name}"]
        assert line(v_ax, "heuristic")[1].tolist() == [0.619, 0.619]
        assert line(acc_ax, "heuristic")[1].tolist() == [0.934, 0.934]
        assert line(v_ax, "both")[1].tolist() == [0.75, 0.75]
        assert line(acc_ax, "both")[1].tolist() == [0.75, 0.75]
        assert line(v_ax, "v only")[1].tolist() == [0.7, 0.7]
        assert "v only" not in [ln.get_label() for ln in acc_ax.get_lines()]


def test_parse_hline_forms_and_errors():
    assert parse_hline("heuristic=0.619") == (
        "heuristic",
        {"mean_V": 0.619, "team_accuracy": 0.619},
    )
    assert parse_hline("h = V:0.6, acc:0.9") == ("h", {"mean_V": 0.6, "team_accuracy": 0.9})
    assert parse_hline("h=team_accuracy:0.9") == ("h", {"team_accuracy": 0.9})
    for text, message in [
        ("heuristic", r"--hline 'heuristic': expected NAME=VALUE"),
        ("=0.5", r"--hline '=0.5': expected"),
        ("h=abc", r"--hline 'h=abc': 'abc' is not a number"),
        ("h=V:0.6,foo:1", r"--hline 'h': metric must be one of .*got 'foo'"),
        ("h=V:nan", r"--hline 'h': V must be a finite number, got nan"),
        ("h=V:1,V:2", r"--hline 'h': the metric 'mean_V' is given twice"),
        ("h=V:1,mean_V:2", r"--hline 'h': the metric 'mean_V' is given twice"),
        ("h=V0.6,acc:1", r"--hline 'h=V0.6,acc:1': 'V0.6' is not KEY:VALUE"),
    ]:
        with pytest.raises(ValueError, match=message):
            parse_hline(text)


def test_bad_logs_name_the_argument_and_the_value(tmp_path):
    with pytest.raises(ValueError, match=r"RUN '.*nowhere': no such run directory or CSV file"):
        read_curve(tmp_path / "nowhere")
    (tmp_path / "empty_dir").mkdir()
    with pytest.raises(ValueError, match=r"RUN '.*empty_dir': the directory has no eval_log"):
        read_curve(tmp_path / "empty_dir")
    bad = tmp_path / "cols.csv"
    bad.write_text("timesteps,mean_reward\n0,0.1\n")
    with pytest.raises(ValueError, match=r"missing column\(s\) \['mean_V', 'team_accuracy'\]"):
        read_curve(bad, what="--group 'g'")
    try:
        read_curve(bad, what="--group 'g'")
    except ValueError as exc:
        assert str(exc).startswith(f"--group 'g' {str(bad)!r}")
    for name, body, message in [
        ("header.csv", "timesteps,mean_V,team_accuracy\n", "no rows after the header"),
        (
            "word.csv",
            "timesteps,mean_V,team_accuracy\n0,0.1,0.2\n5,high,0.3\n",
            "line 3, column 'mean_V' must be a number, got 'high'",
        ),
        (
            "frac.csv",
            "timesteps,mean_V,team_accuracy\n0.5,0.1,0.2\n",
            "line 2, 'timesteps' must be a whole number >= 0, got 0.5",
        ),
        (
            "twice.csv",
            "timesteps,mean_V,team_accuracy\n7,0.1,0.2\n7,0.1,0.2\n",
            "timesteps 7 is logged twice",
        ),
    ]:
        path = tmp_path / name
        path.write_text(body)
        with pytest.raises(ValueError, match=message):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                read_curve(path)


def test_missing_wall_time_plots_against_robot_steps_only(tmp_path):
    no_time = read_curve(write_run(tmp_path, "a", [0, 10], [0.5, 0.6], [0.9, 0.95]))
    with pytest.warns(
        UserWarning, match=r"no 'wall_time_s' column .*\['a'\]: plotted against robot steps only"
    ):
        fig = curves_figure([no_time])
    assert set(axes_by_label(fig)) == {"mean_V/robot_steps", "team_accuracy/robot_steps"}
    timed = read_curve(write_run(tmp_path, "b", [0, 10], [0.5, 0.6], [0.9, 0.95], [0, 36]))
    with pytest.warns(UserWarning, match=r"\['a'\]: left out of the hours panels"):
        axes = axes_by_label(curves_figure([no_time, timed]))
    labels = [ln.get_label() for ln in axes["mean_V/hours"].get_lines()]
    assert labels == ["b"]
    assert line(axes["mean_V/hours"], "b")[0].tolist() == [0.0, 0.01]


def test_plot_curves_checks_its_arguments_and_writes_the_image(tmp_path):
    run = write_run(tmp_path, "a", [0, 10], [0.5, 0.6], [0.9, 0.95], [0, 36])
    with pytest.raises(ValueError, match=r"--label: give one label per RUN \(1 runs"):
        plot_curves([run], tmp_path / "f.png", labels=["x", "y"])
    with pytest.raises(ValueError, match=r"--out '.*f.txt': the suffix must be one of"):
        plot_curves([run], tmp_path / "f.txt")
    with pytest.raises(ValueError, match=r"--group 'g': the pattern '.*nope\*' matches nothing"):
        plot_curves([], tmp_path / "f.png", groups={"g": [str(tmp_path / "nope*")]})
    with pytest.raises(ValueError, match="give at least one RUN or --group"):
        plot_curves([], tmp_path / "f.png")
    out = plot_curves([run], tmp_path / "sub" / "f.png", hlines={"h": 0.7})
    assert out == tmp_path / "sub" / "f.png"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_groups_by_glob_and_exits_2_on_usage_errors(tmp_path, capsys):
    for k in range(2):
        write_run(tmp_path, f"seed{k}", [0, 10], [0.5, 0.6 + k / 10], [0.9, 0.95])
    out = tmp_path / "fig.png"
    assert main(["--group", f"recipe={tmp_path}/seed*", "--out", str(out)]) == out
    captured = capsys.readouterr()
    assert f"wrote {out}" in captured.out
    assert "warning: no 'wall_time_s' column" in captured.err
    for argv, message in [
        ([str(tmp_path / "missing"), "--out", str(out)], "RUN '"),
        ([str(tmp_path / "seed0"), "--out", str(out), "--hline", "bad"], "--hline 'bad'"),
        (["--group", "recipe", "--out", str(out)], "--group 'recipe': expected LABEL=RUN"),
        ([str(tmp_path / "seed0"), "--label", "a", "b", "--out", str(out)], "--label"),
        (["--out", str(out)], "give at least one RUN or --group"),
    ]:
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        assert message in capsys.readouterr().err
