"""benchmarks/soak.py: its floor flag reaches the env it steps."""

import json

import pytest

import envs
from benchmarks import soak
from common.versions import library_versions


@pytest.mark.parametrize(
    ("flags", "painted"), [([], True), (["--paint-floor"], True), (["--no-paint-floor"], False)]
)
def test_the_floor_flags_reach_the_env_and_the_json(tmp_path, monkeypatch, flags, painted):
    built = []
    make = envs.parallel_env

    def spy(*args, **kwargs):
        env = make(*args, **kwargs)
        built.append((env.config.paint_floor, env.world.floor.enabled))
        return env

    monkeypatch.setattr(envs, "parallel_env", spy)
    out = tmp_path / "soak.json"
    argv = ["--steps", "2", "--every", "1", "--scenario", "clear", "--json", str(out)]
    result = soak.main([*argv, *flags])
    assert built == [(painted, painted)]
    assert result["paint_floor"] is painted and result["steps"] == 2
    written = json.loads(out.read_text())
    assert written == {**result, "versions": library_versions()}
