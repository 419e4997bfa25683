"""Property tests of the parallel env with hypothesis: arbitrary action sequences.

``tests/envs/test_api.py`` checks the spaces over one seeded rollout per preset and
``tests/envs/test_world.py`` one rejected call and one clipped call right after ``reset``;
here hypothesis draws whole sequences: actions of any numeric dtype and container with any
finite value (far out of ``[-1, 1]`` included), episode ends, and rejected calls
interleaved at any point of an episode. Examples are few (each env step costs ~30 ms).
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import envs
from envs.observations import INDEX
from tests.envs.helpers import same

MAX_CYCLES = 5
DTYPES = ("float16", "float32", "float64", "int8", "int16", "int32", "int64", "uint8", "uint64")
ENV_SETTINGS = settings(
    max_examples=10,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    # No shrinking: one example costs up to ~0.5 s, shrinking a failure would take minutes.
    phases=[Phase.explicit, Phase.reuse, Phase.generate],
)


@st.composite
def action(draw):
    """A valid action: any finite value, any numeric dtype, as an array, list or tuple."""
    dtype = np.dtype(draw(st.sampled_from(DTYPES)))
    if draw(st.booleans()):  # mostly near the box, sometimes anything finite
        kind = dtype.kind
        lo, hi = (-3, 3) if kind in "fi" else (0, 3)
        elements = st.floats(lo, hi, width=16) if kind == "f" else st.integers(lo, hi)
    else:
        elements = hnp.from_dtype(dtype, allow_nan=False, allow_infinity=False)
    value = draw(hnp.arrays(dtype, (2,), elements=elements))
    container = draw(st.sampled_from(["array", "list", "tuple"]))
    if container == "list":
        return value.tolist()
    if container == "tuple":
        return tuple(value.tolist())
    return value


def joint_action(agents):
    return st.fixed_dictionaries({a: action() for a in agents})


def _valid(agents):
    return {a: np.zeros(2, np.float32) for a in agents}


def _with(agent, value):
    def make(agents):
        out = _valid(agents)
        out[agent] = value
        return out

    return make


# (name, builder of the bad call from the live agents, exception type, text the message names)
BAD_CALLS = [
    ("missing", lambda agents: {a: np.zeros(2) for a in agents[:-1]}, ValueError, "missing"),
    ("extra", lambda agents: {**_valid(agents), "robot_7": np.zeros(2)}, ValueError, "robot_7"),
    ("nan", _with("robot_2", np.array([0.3, np.nan])), ValueError, "robot_2 must be finite"),
    ("inf", _with("robot_0", [-np.inf, 0.0]), ValueError, "robot_0 must be finite"),
    (
        "float16 inf",
        _with("robot_1", np.array([0.0, np.inf], np.float16)),
        ValueError,
        "robot_1 must be finite",
    ),
    ("shape 3", _with("robot_1", np.zeros(3)), ValueError, "robot_1 must have shape (2,)"),
    ("shape 1x2", _with("robot_0", np.zeros((1, 2))), ValueError, "robot_0 must have shape"),
    ("scalar", _with("robot_2", 0.5), ValueError, "robot_2 must have shape"),
    ("string", _with("robot_0", "forward"), TypeError, "robot_0"),
    ("none", _with("robot_1", None), TypeError, "robot_1"),
    ("bool", _with("robot_2", np.array([True, False])), TypeError, "robot_2"),
    ("complex", _with("robot_0", np.array([1j, 0.0])), TypeError, "robot_0"),
    ("object", _with("robot_1", [object(), 0.0]), TypeError, "robot_1"),
    ("list of actions", lambda agents: [np.zeros(2)] * len(agents), TypeError, "dict"),
]


@pytest.fixture(scope="module")
def preset_envs():
    made = {s: envs.parallel_env(s, max_cycles=MAX_CYCLES) for s in envs.SCENARIOS}
    yield made
    for env in made.values():
        env.close()


@pytest.fixture(scope="module")
def twin_envs():
    a = envs.parallel_env("hard", max_cycles=MAX_CYCLES)
    b = envs.parallel_env("hard", max_cycles=MAX_CYCLES)
    yield a, b
    a.close()
    b.close()


def _check_outputs(env, obs, rewards, terminations, truncations, infos, cycle):
    assert set(obs) == set(rewards) == set(terminations) == set(truncations) == set(infos)
    for agent, o in obs.items():
        space = env.observation_space(agent)
        assert o.dtype == np.float32 and o.shape == space.shape
        assert np.isfinite(o).all() and space.contains(o), (agent, o)
    values = list(rewards.values())
    assert all(isinstance(r, float) and np.isfinite(r) for r in values)
    assert values.count(values[0]) == len(values)  # one team reward
    assert not any(terminations.values())
    assert all(t == (cycle >= MAX_CYCLES) for t in truncations.values())
    assert all(info["cycle"] == cycle for info in infos.values())
    state = env.state()
    assert env.state_space.contains(state) and np.isfinite(state).all()


@ENV_SETTINGS
@given(
    scenario=st.sampled_from(envs.SCENARIOS),
    seed=st.integers(0, 2**31 - 1),
    length=st.integers(1, 2 * MAX_CYCLES),
    data=st.data(),
)
def test_any_action_sequence_keeps_observations_in_their_spaces(
    preset_envs, scenario, seed, length, data
):
    env = preset_envs[scenario]
    obs, infos = env.reset(seed=seed)
    for agent, o in obs.items():
        assert env.observation_space(agent).contains(o)
    cycle = 0
    for _ in range(length):
        if not env.agents:
            obs, infos = env.reset(seed=seed + 1)
            cycle = 0
        actions = data.draw(joint_action(env.agents))
        out = env.step(actions)
        cycle += 1
        _check_outputs(env, *out, cycle)
        for agent, a in actions.items():
            # The observation reports the command as applied: the action clipped to [-1, 1].
            applied = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0).astype(np.float32)
            o = out[0][agent]
            assert o[INDEX["last_speed"]] == applied[0]
            assert o[INDEX["last_turn"]] == applied[1]


@ENV_SETTINGS
@given(
    seed=st.integers(0, 2**31 - 1),
    plan=st.lists(
        st.tuples(st.booleans(), st.sampled_from(range(len(BAD_CALLS)))),
        min_size=1,
        max_size=2 * MAX_CYCLES,
    ),
    data=st.data(),
)
def test_rejected_calls_and_out_of_range_values_change_nothing(twin_envs, seed, plan, data):
    """Env ``a`` sees raw actions with rejected calls in between; env ``b`` only the clipped
    float64 actions. The two trajectories are bit-identical, episode ends included."""
    a, b = twin_envs
    assert same(a.reset(seed=seed), b.reset(seed=seed))
    for bad_first, which in plan:
        if not a.agents:
            with pytest.raises(RuntimeError, match="episode ended"):
                a.step({k: np.zeros(2) for k in a.possible_agents})
            assert same(a.reset(), b.reset())
        if bad_first:
            name, build, exc, needle = BAD_CALLS[which]
            with pytest.raises(exc) as err:
                a.step(build(list(a.agents)))
            assert needle in str(err.value), name
        actions = data.draw(joint_action(a.agents))
        clipped = {
            k: np.clip(np.asarray(v, dtype=np.float64), -1.0, 1.0) for k, v in actions.items()
        }
        assert same(a.step(actions), b.step(clipped))
    assert np.array_equal(a.state(), b.state())
