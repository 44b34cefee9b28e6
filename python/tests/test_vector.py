"""The vector environment: equal to N single environments under Gymnasium's SyncVectorEnv
(next-step autoreset), step for step."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from conftest import same

import uas_workbench


def _pair(name, n, **overrides):
    sync = SyncVectorEnv(
        [lambda: uas_workbench.make(name, **overrides) for _ in range(n)],
        autoreset_mode=AutoresetMode.NEXT_STEP,
    )
    return sync, uas_workbench.make_vec(name, n, **overrides)


@pytest.mark.parametrize(
    "name,overrides",
    [
        ("static_circle", {"episode.max_steps": 40}),
        ("static_circle_noisy_position", {}),
        ("moving_stochastic", {}),
        ("moving_deterministic", {}),
    ],
)
def test_vector_env_equals_n_single_envs(name, overrides):
    n = 5
    sync, vec = _pair(name, n, **overrides)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    o1, i1 = sync.reset(seed=11)
    o2, i2 = vec.reset(seed=11)
    assert same(o1, o2) and same(i1, i2)
    rng = np.random.default_rng(5)
    ends = 0
    for _ in range(700):
        a = rng.uniform(-1, 1, vec.action_space.shape).astype(np.float32)
        s = sync.step(a)
        v = vec.step(a)
        assert v[0].dtype == np.float32 and v[1].dtype == np.float32
        assert same(s[0], v[0])
        assert np.array_equal(s[1], v[1])  # SyncVectorEnv keeps rewards as float64
        assert same(s[2], v[2]) and same(s[3], v[3])
        assert same(s[4], v[4])
        ends += int(v[2].sum() + v[3].sum())
    assert ends >= n  # every environment went through autoreset at least once on average


def test_autoreset_is_next_step():
    vec = uas_workbench.make_vec("static_circle", 2, **{"episode.max_steps": 3})
    vec.reset(seed=0)
    a = np.zeros((2, 1), np.float32)
    for _ in range(2):
        _, _, term, trunc, _ = vec.step(a)
        assert not trunc.any()
    obs, rew, term, trunc, info = vec.step(a)
    assert trunc.all() and info["steps"].tolist() == [3, 3]
    last = obs
    obs, rew, term, trunc, info = vec.step(a)  # the reset step: action ignored
    assert (rew == 0).all() and not term.any() and not trunc.any()
    assert info["steps"].tolist() == [0, 0] and not np.array_equal(obs, last)


def test_seed_list_and_reset_mask():
    vec = uas_workbench.make_vec("moving_stochastic", 3)
    single = [uas_workbench.make("moving_stochastic") for _ in range(3)]
    obs, _ = vec.reset(seed=[7, 8, 9])
    for i, env in enumerate(single):
        assert np.array_equal(obs[i], env.reset(seed=7 + i)[0])
    again, _ = vec.reset(seed=[1, 1, 1], options={"reset_mask": [False, True, False]})
    assert np.array_equal(again[0], obs[0]) and np.array_equal(again[2], obs[2])
    assert np.array_equal(again[1], single[0].reset(seed=1)[0])


def test_bad_shapes():
    vec = uas_workbench.make_vec("static_circle", 4)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="actions has 3 values, expected 4"):
        vec.step(np.zeros(3, np.float32))
    with pytest.raises(ValueError):
        uas_workbench.make_vec("static_circle", 0)
