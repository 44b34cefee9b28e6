"""The single environment: Gymnasium's checker, registration, seeding, info, overrides."""

from __future__ import annotations

import copy
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from conftest import same

import uas_workbench
from conftest import EXPERIMENTS

# check_env's only remarks: observations are unbounded Boxes (normalised features of an
# unbounded map; the experiment file sets the scales), which it flags as "probably too low/high".
ALLOWED = ("space minimum value is -infinity", "space maximum value is infinity")


def _check(env):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    unexpected = [str(w.message) for w in caught if not any(a in str(w.message) for a in ALLOWED)]
    assert not unexpected, unexpected


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_check_env_passes(name):
    _check(uas_workbench.make(name))
    _check(gym.make(uas_workbench.env_id(name)).unwrapped)


def test_registered_ids():
    assert sorted(uas_workbench.ENV_IDS.values()) == sorted(EXPERIMENTS)
    env = gym.make("uas_workbench/MovingStochastic-v0")
    assert env.unwrapped.experiment.name == "moving_stochastic"
    assert env.observation_space.shape == (3 + 2 + 3 * 7,)
    env = gym.make("uas_workbench/StaticCircle-v0", **{"reward.c_g": 0.5})
    assert "c_g = 0.5" in env.unwrapped.experiment.to_toml()
    envs = gym.make_vec("uas_workbench/StaticRect-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(envs, uas_workbench.UasVectorEnv) and envs.num_envs == 3


def _rollout(env, seed, steps, action_seed=0):
    rng = np.random.default_rng(action_seed)
    out = [env.reset(seed=seed)]
    for _ in range(steps):
        a = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, term, trunc, info))
        if term or trunc:
            out.append(env.reset())
    return out


@pytest.mark.parametrize("name", ["static_circle_noisy_position", "moving_stochastic", "moving_deterministic"])
def test_same_seed_same_trajectory(name):
    a = _rollout(uas_workbench.make(name), 42, 700)
    b = _rollout(uas_workbench.make(name), 42, 700)
    assert len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    # Episodes after the first continue the generator's stream: also reproduced above. Another
    # seed gives another episode (moving_deterministic is one fixed scenario: the same start).
    c = _rollout(uas_workbench.make(name), 43, 700)
    assert same(a[0][0], c[0][0]) == (name == "moving_deterministic")


def test_first_reset_without_seed_is_random():
    o1, _ = uas_workbench.make("moving_stochastic").reset()
    o2, _ = uas_workbench.make("moving_stochastic").reset()
    assert not np.array_equal(o1, o2)


def test_info_and_spaces():
    env = uas_workbench.make("moving_stochastic")
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == env.observation_space.shape
    assert tuple(info) == uas_workbench.INFO_KEYS
    assert info["steps"] == 0 and info["conflict_steps"] == 0 and not info["conflict"]
    assert len(env.experiment.observation_components) == obs.shape[0]
    conflicts = 0
    for _ in range(450):
        # Fly straight at the goal: with intruders around, some steps are conflicts.
        obs, r, term, trunc, info = env.step(np.zeros(1, np.float32))
        assert isinstance(r, float) and info["separation_m"] >= 0
        conflicts += info["conflict"]
        assert info["conflict_steps"] == conflicts
        assert info["min_separation_m"] <= info["separation_m"]
        if term or trunc:
            break
    assert info["is_success"] == (info["goal_reached"] and info["conflict_steps"] == 0)
    state = env.state()
    assert len(state["intruders"]) == 3 and set(state) >= {"position_m", "heading_rad", "goal_m"}


def test_fixed_start_option():
    env = uas_workbench.make("static_circle")
    env.reset(seed=1, options={"start": (0.0, 2000.0)})
    assert env.state()["start_m"] == (0.0, 2000.0)


def test_step_before_reset_is_refused():
    with pytest.raises(gym.error.ResetNeeded):
        uas_workbench.make("static_circle").step(np.zeros(1, np.float32))


def test_overrides_as_keywords_dict_and_cli_strings():
    a = uas_workbench.make("static_circle", **{"reward.c_g": 0.01, "obstacles.0.radius_m": 300})
    b = uas_workbench.make("static_circle", set={"reward.c_g": 0.01, "obstacles.0.radius_m": 300})
    c = uas_workbench.make("static_circle", set=["reward.c_g=0.01", "obstacles.0.radius_m=300"])
    assert a.experiment.to_toml() == b.experiment.to_toml() == c.experiment.to_toml()
    assert "c_g = 0.01" in a.experiment.to_toml()
    d = uas_workbench.make("moving_stochastic", **{"uncertainty.kind": "none", "dynamics.speed_control": True})
    assert d.action_space.shape == (2,)
    e = uas_workbench.make("experiments/static_rect.toml")
    assert e.experiment.name == "static_rect"


BAD = [
    ["reward.bogus=1"],
    ["reward.c_g=\"fast\""],
    ["dynamics.dt_s=0"],
    ["obstacles.5.radius_m=300"],
    ["reward.c_g"],
    ["episode.max_steps=-3"],
]


@pytest.mark.parametrize("spec", BAD)
def test_bad_overrides_raise_the_cli_message(spec, workbench):
    with pytest.raises(ValueError) as err:
        uas_workbench.make("static_circle", set=spec)
    cli = workbench("eval", "static_circle", "--policy", "straight", *[f"--set={s}" for s in spec], check=False)
    assert cli.returncode == 2
    assert cli.stderr.strip() == f"error: {err.value}"


def test_bad_keyword_override_and_unknown_experiment(workbench):
    with pytest.raises(ValueError, match="--set reward.bogus=1: "):
        uas_workbench.make("static_circle", **{"reward.bogus": 1})
    with pytest.raises(ValueError) as err:
        uas_workbench.make("no_such_case")
    cli = workbench("eval", "no_such_case", "--policy", "straight", check=False)
    assert cli.stderr.strip() == f"error: {err.value}"


def test_deepcopy_continues_alike_and_experiments_pickle():
    env = uas_workbench.make("moving_stochastic", **{"reward.c_g": 0.02})
    env.reset(seed=4)
    for _ in range(10):
        env.step(np.zeros(1, np.float32))
    twin = copy.deepcopy(env)
    act = np.full(1, 0.3, np.float32)
    a = [env.step(act) for _ in range(60)] + [env.reset()]
    b = [twin.step(act) for _ in range(60)] + [twin.reset()]
    assert same(a, b)
    exp = pickle.loads(pickle.dumps(env.experiment))
    assert exp.to_toml() == env.experiment.to_toml() and "c_g = 0.02" in exp.to_toml()
    vec = uas_workbench.make_vec("static_circle_noisy_position", 3)
    vec.reset(seed=2)
    vtwin = copy.deepcopy(vec)
    acts = np.zeros((3, 1), np.float32)
    assert all(same(vec.step(acts)[0], vtwin.step(acts)[0]) for _ in range(30))


def _intruder_speeds(env, seeds):
    speeds = []
    for s in seeds:
        env.reset(seed=s)
        speeds += [float(np.hypot(vx, vy)) for (_, _, vx, vy) in env.state()["intruders"]]
    return np.array(speeds)


def test_randomized_experiment_draws_at_every_reset_unless_told_not_to():
    robust = "experiments/moving_stochastic_robust.toml"  # intruder speeds uniform in [15, 30] m/s
    drawn = _intruder_speeds(uas_workbench.make(robust), range(20))
    assert len(np.unique(drawn.round(3))) > 30
    assert drawn.min() >= 15.0 - 1e-3 and drawn.max() <= 30.0 + 1e-3
    again = _intruder_speeds(uas_workbench.make(robust), range(20))
    assert np.array_equal(drawn, again)  # seeded
    nominal = _intruder_speeds(uas_workbench.make(robust, randomize=False), range(5))
    assert np.allclose(nominal, 20.0, atol=1e-3)
    # The curriculum (from the nominal scenario at progress 0) is the caller's to tell.
    env = uas_workbench.make(robust)
    env.set_training_progress(0.0)
    assert np.allclose(_intruder_speeds(env, range(5)), 20.0, atol=1e-3)
    with pytest.raises(ValueError, match=r"training progress must be in \[0, 1\]"):
        env.set_training_progress(1.5)
    vec = uas_workbench.make_vec(robust, 4)
    obs, _ = vec.reset(seed=0)
    vec.set_training_progress(0.25)
    assert obs.shape == (4, vec.experiment.observation_dim)
