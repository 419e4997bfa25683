"""A policy trained with the proximity ring records it and is evaluated with it."""

import json
from pathlib import Path

import pytest

from agents import learned
from agents.runner import evaluate
from agents.training.config import TrainConfig
from agents.training.loop import train
from envs.observations import SIZE
from tests.agents.helpers import TINY_SAC_RUN


@pytest.fixture(scope="module")
def ring_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ring")
    run = dict(TINY_SAC_RUN, env_settings={"range_beams": 4, "range_max_m": 1.5})
    return Path(train(TrainConfig(30, out=out, **run), progress_bar=False).out)


def test_the_ring_is_in_the_metadata_and_the_model(ring_run):
    meta = json.loads((ring_run / "policy_meta.json").read_text())
    assert meta["obs_size"] == SIZE + 4
    assert meta["observation_fields"][SIZE:] == [f"range_{k}" for k in range(4)]
    assert meta["env_overrides"]["range_beams"] == 4
    policy = learned.load_learned_policy(ring_run)
    assert policy.obs_size == SIZE + 4
    assert tuple(policy.model.observation_space.shape) == (SIZE + 4,)


def test_evaluation_gives_the_policy_its_ring_unless_told_otherwise(ring_run):
    model = str(ring_run / "model.zip")
    result = evaluate(model, "clear", 1, 3, max_cycles=4, progress=False)
    assert result["steps"] == 4
    # the same ring asked for explicitly: the same episode, bit for bit
    again = evaluate(
        model,
        "clear",
        1,
        3,
        max_cycles=4,
        progress=False,
        env_overrides={"range_beams": 4, "range_max_m": 1.5},
    )
    assert again["per_episode"] == result["per_episode"]
    with pytest.raises(ValueError, match=r"range_beams=4.*\(" + str(SIZE + 2)):
        evaluate(
            model, "clear", 1, 3, max_cycles=4, progress=False, env_overrides={"range_beams": 2}
        )


def test_a_policy_without_a_ring_refuses_an_env_with_one(tmp_path):
    run = train(TrainConfig(30, out=tmp_path, **TINY_SAC_RUN), progress_bar=False)
    with pytest.raises(ValueError, match=rf"shape \({SIZE},\), the env gives \({SIZE + 3},\)"):
        evaluate(
            str(Path(run.out) / "model.zip"),
            "clear",
            1,
            0,
            max_cycles=4,
            progress=False,
            env_overrides={"range_beams": 3},
        )
