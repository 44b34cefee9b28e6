"""Several aircraft from Python: the PettingZoo ParallelEnv passes PettingZoo's own API test,
repeats per seed and agrees with `workbench eval`'s episode; the project's vector form (what
SB3 trains on) rows every agent and resets finished episodes."""

from __future__ import annotations

import json

import numpy as np
import pytest

pettingzoo = pytest.importorskip("pettingzoo")
from pettingzoo.test import parallel_api_test  # noqa: E402

import uas_workbench  # noqa: E402


@pytest.mark.parametrize("name", ["multi_swap_2", "multi_circle_8", "multi_moving_mixed", "multi_circle_8_mixed"])
def test_parallel_api(name):
    env = uas_workbench.parallel_env(name)
    parallel_api_test(env, num_cycles=500)


def test_agents_are_the_learning_aircraft():
    env = uas_workbench.parallel_env("multi_circle_8_mixed")
    # Aircraft 0, 2, 4, 6 are flown by the velocity-obstacle planner.
    assert env.possible_agents == ["aircraft_1", "aircraft_3", "aircraft_5", "aircraft_7"]
    obs, _ = env.reset(seed=3)
    assert obs["aircraft_1"].shape == (env.experiment.observation_dim,)
    assert len(env.state()["aircraft"]) == 8


def _fly(env, seed):
    obs, _ = env.reset(seed=seed)
    trace = [sorted((a, o.tobytes()) for a, o in obs.items())]
    rewards = {a: 0.0 for a in env.possible_agents}
    while env.agents:
        actions = {a: np.array([0.3 * np.sin(len(trace) + i)], np.float32) for i, a in enumerate(env.agents)}
        obs, r, term, trunc, infos = env.step(actions)
        trace.append(sorted((a, o.tobytes()) for a, o in obs.items()))
        for a, x in r.items():
            rewards[a] += x
    return trace, rewards, infos


def test_a_seed_repeats_its_episode_and_agents_leave():
    env = uas_workbench.parallel_env("multi_crossing_4")
    a = _fly(env, 11)
    b = _fly(env, 11)
    assert a[0] == b[0] and a[1] == b[1]
    assert a[0] != _fly(env, 12)[0]
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_straight_matches_workbench_eval(workbench, tmp_path):
    """Zero actions hold the initial heading, at the goal: the returns equal `workbench eval
    --policy straight`'s first episode's per-agent returns (same seed, same Rust environment)
    to 1e-4 (`straight` re-aims every step, by rounding-sized turns: 1e-5 measured)."""
    out = tmp_path / "eval"
    workbench("eval", "multi_crossing_4", "--policy", "straight", "--set", "evaluation.protocol.episodes=1", "--out", str(out))
    summary = json.loads((out / "eval_summary.json").read_text())
    want = [row["return"] for row in summary["per_episode"]]
    env = uas_workbench.parallel_env("multi_crossing_4")
    env.reset(seed=summary["per_episode"][0]["seed"])
    got = {a: 0.0 for a in env.possible_agents}
    while env.agents:
        _, r, *_ = env.step({a: np.zeros(1, np.float32) for a in env.agents})
        for a, x in r.items():
            got[a] += x
    assert [got[a] for a in env.possible_agents] == pytest.approx(want, rel=1e-4)


def test_the_vector_form_rows_every_agent_and_resets_finished_episodes():
    """The vector form SB3 trains on (``sb3_vec_env`` wraps it): 3 episodes × 2 agents; a row
    that ends reports done with its last observation, reads zeros until its episode ends,
    and the episode restarts."""
    from uas_workbench.multi import MultiAgentRows

    venv = MultiAgentRows("multi_swap_2", 3)
    assert venv.num_envs == 6
    venv.seed(5)
    obs = venv.reset()
    assert obs.shape == (6, venv.observation_space.shape[0]) and np.abs(obs).sum(1).min() > 0
    ended = 0
    for _ in range(400):
        obs, rewards, dones, infos = venv.step(np.zeros((6, 1), np.float32))
        for r in np.flatnonzero(dones):
            ended += 1
            assert infos[r]["terminal_observation"].shape == obs[r].shape
            assert "TimeLimit.truncated" in infos[r]
    # Straight flights of about 170 s: every row ended at least twice in 400 steps.
    assert ended >= 12, ended
    # Seeded resets repeat across instances.
    other = MultiAgentRows("multi_swap_2", 3)
    other.seed(5)
    venv.seed(5)
    assert np.array_equal(venv.reset(), other.reset())


def test_single_env_refuses_a_multi_agent_scenario():
    with pytest.raises(ValueError, match="parallel_env"):
        uas_workbench.make("multi_circle_8")
