"""Several aircraft from Python: a PettingZoo ``ParallelEnv`` over the workbench's Rust
multi-agent environment (the one ``workbench run`` and ``workbench eval`` fly).

Every learning aircraft of a ``multi_…`` scenario is an agent (``aircraft_<k>``, ``k`` its
``[[aircraft]]`` index); the others are flown by their ``control`` in Rust. An agent that
reaches its goal, is ended by a conflict (``multi.conflict_ends``) or is truncated leaves
``env.agents`` after that step, as PettingZoo's parallel API asks::

    import uas_workbench
    env = uas_workbench.parallel_env("multi_circle_8")
    obs, infos = env.reset(seed=1)
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)

``pettingzoo`` is needed for this module only (``pip install pettingzoo``).
"""

from __future__ import annotations

import os
import secrets
from typing import Any, Iterable, Mapping

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from . import _native, load_experiment

Experiment = _native.Experiment


class UasParallelEnv(ParallelEnv):
    """A multi-agent scenario as a PettingZoo ``ParallelEnv``.

    Observations are float32 vectors of ``experiment.observation_dim`` (the paper's state with
    the other aircraft in the intruder slots), actions float32 in [-1, 1] (heading change, then
    speed with speed control). ``reset(seed=s)`` seeds the episode's draws as
    ``workbench eval``'s episode with seed ``s``; ``reset()`` continues the streams.
    ``state()`` is the ground truth: every aircraft's position, heading, speed and goal and the
    scripted intruders' positions.
    """

    metadata = {"name": "uas_workbench_multi_v0", "render_modes": []}

    def __init__(
        self,
        experiment: str | os.PathLike | Experiment = "multi_circle_8",
        *,
        experiments_dir: str | os.PathLike | None = None,
        set: Iterable[str] | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r} is not supported: use None")
        self.render_mode = None
        self.experiment = load_experiment(
            experiment, experiments_dir=experiments_dir, set=set, **overrides
        )
        self._env = _native.MultiEnv(self.experiment, secrets.randbits(63))
        self._index = list(self._env.learners)
        self.possible_agents = [f"aircraft_{k}" for k in self._index]
        self.agents: list[str] = []
        d, a = self.experiment.observation_dim, self.experiment.action_dim
        self._obs_space = spaces.Box(-np.inf, np.inf, (d,), np.float32)
        self._act_space = spaces.Box(-1.0, 1.0, (a,), np.float32)
        self.observation_spaces = {ag: self._obs_space for ag in self.possible_agents}
        self.action_spaces = {ag: self._act_space for ag in self.possible_agents}
        self._zero = np.zeros(a, np.float32)
        self._seeded = False

    def __getstate__(self):
        # Copies (SuperSuit's vectorisation pickles the env) rebuild the Rust environment from
        # the experiment, unseeded: seed them with reset(seed=…).
        state = self.__dict__.copy()
        del state["_env"]
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._env = _native.MultiEnv(self.experiment, secrets.randbits(63))
        self._seeded = False
        self.agents = []

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is None and not self._seeded:
            seed = secrets.randbits(63)
        if seed is not None:
            self._seeded = True
        obs, infos = self._env.reset(None if seed is None else int(seed))
        self.agents = list(self.possible_agents)
        return (
            {ag: np.asarray(o, np.float32) for ag, o in zip(self.possible_agents, obs)},
            {ag: dict(i) for ag, i in zip(self.possible_agents, infos)},
        )

    def step(self, actions: Mapping[str, Any]):
        if not self.agents:
            raise RuntimeError("step after every agent has left: call reset first")
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise ValueError(f"actions for agents not in the airspace: {sorted(unknown)}")
        rows = [
            np.asarray(actions.get(ag, self._zero), np.float32).reshape(-1).tolist()
            for ag in self.possible_agents
        ]
        (obs, rewards, terms, truncs), infos = self._env.step(rows)
        out = ({}, {}, {}, {}, {})
        for ag, o, r, te, tr, i in zip(self.possible_agents, obs, rewards, terms, truncs, infos):
            if o is None:
                continue
            out[0][ag] = np.asarray(o, np.float32)
            out[1][ag] = float(r)
            out[2][ag] = bool(te)
            out[3][ag] = bool(tr)
            out[4][ag] = dict(i)
        self.agents = [ag for ag in self.agents if not (out[2].get(ag) or out[3].get(ag))]
        return out

    def state(self) -> dict:
        return dict(self._env.state())

    def render(self):
        return None

    def close(self):
        pass


def parallel_env(
    experiment: str | os.PathLike | Experiment = "multi_circle_8",
    *,
    experiments_dir: str | os.PathLike | None = None,
    set: Iterable[str] | Mapping[str, Any] | None = None,
    **overrides: Any,
) -> UasParallelEnv:
    """:class:`UasParallelEnv` of ``experiment`` (a ``multi_…`` name or TOML path) with
    ``--set`` overrides."""
    return UasParallelEnv(experiment, experiments_dir=experiments_dir, set=set, **overrides)


class MultiAgentRows:
    """The vector form for single-agent learners such as Stable-Baselines3: ``episodes``
    episodes of a multi-agent scenario, every learning aircraft one row
    (``num_envs = episodes × agents``), in SB3's ``VecEnv`` conventions (``reset() → obs``,
    ``step(actions) → obs, rewards, dones, infos``, ``infos[i]["terminal_observation"]`` and
    ``"TimeLimit.truncated"`` at a row's end).

    A row whose aircraft has left reads a zero observation with reward 0 and ``done`` False
    until its episode ends ("black death", as SuperSuit's wrapper does — SB3 cannot drop rows
    as the workbench's own trainer does); when every aircraft of an episode has left, the
    episode resets and its rows start again. :func:`sb3_vec_env` gives this as a
    ``stable_baselines3`` ``VecEnv``. (SuperSuit's own conversion does not end our episodes:
    its ``black_death_v3`` ends an episode only when every agent is both terminated *and*
    truncated.)
    """

    def __init__(self, experiment="multi_swap_2", episodes: int = 8, *, experiments_dir=None, set=None, **overrides):
        self.experiment = load_experiment(experiment, experiments_dir=experiments_dir, set=set, **overrides)
        if episodes < 1:
            raise ValueError("episodes must be >= 1")
        self._envs = [_native.MultiEnv(self.experiment, secrets.randbits(63)) for _ in range(episodes)]
        self.agents = len(self._envs[0].learners)
        self.num_envs = episodes * self.agents
        d, a = self.experiment.observation_dim, self.experiment.action_dim
        self.observation_space = spaces.Box(-np.inf, np.inf, (d,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (a,), np.float32)
        self._obs = np.zeros((self.num_envs, d), np.float32)
        self._live = np.ones(self.num_envs, bool)
        self._actions = None
        self._seed = None

    def seed(self, seed: int | None = None):
        self._seed = seed
        return [None if seed is None else seed + i for i in range(len(self._envs))]

    def reset(self):
        for i, env in enumerate(self._envs):
            seed = None if self._seed is None else self._seed + i
            obs, _ = env.reset(seed)
            self._obs[i * self.agents : (i + 1) * self.agents] = obs
        self._seed = None
        self._live[:] = True
        return self._obs.copy()

    def step_async(self, actions):
        self._actions = np.asarray(actions, np.float32).reshape(self.num_envs, -1)

    def step_wait(self):
        n, m = self.num_envs, self.agents
        rewards = np.zeros(n, np.float32)
        dones = np.zeros(n, bool)
        infos = [{} for _ in range(n)]
        for i, env in enumerate(self._envs):
            rows = slice(i * m, (i + 1) * m)
            (obs, rew, term, trunc), info = env.step(self._actions[rows].tolist())
            for j in range(m):
                r = i * m + j
                if obs[j] is None:
                    self._obs[r] = 0.0
                    continue
                self._obs[r] = obs[j]
                rewards[r] = rew[j]
                if term[j] or trunc[j]:
                    dones[r] = True
                    infos[r] = dict(info[j])
                    infos[r]["terminal_observation"] = self._obs[r].copy()
                    infos[r]["TimeLimit.truncated"] = bool(trunc[j] and not term[j])
                    self._obs[r] = 0.0
            if not any(env.flying(k) for k in range(env.aircraft_count)):
                first, _ = env.reset(None)
                self._obs[rows] = first
        return self._obs.copy(), rewards, dones, infos

    def step(self, actions):
        self.step_async(actions)
        return self.step_wait()

    def close(self):
        pass

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name, value, indices=None):
        setattr(self, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [getattr(self, method_name)(*args, **kwargs)] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._indices(indices))

    def _indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else list(indices)


def sb3_vec_env(experiment="multi_swap_2", episodes: int = 8, **kwargs):
    """:class:`MultiAgentRows` as a Stable-Baselines3 ``VecEnv`` (needs ``stable_baselines3``)."""
    from stable_baselines3.common.vec_env import VecEnv

    class UasMultiAgentVecEnv(MultiAgentRows, VecEnv):
        def __init__(self):
            MultiAgentRows.__init__(self, experiment, episodes, **kwargs)
            VecEnv.__init__(self, self.num_envs, self.observation_space, self.action_space)

        def get_images(self):
            return []

    return UasMultiAgentVecEnv()
