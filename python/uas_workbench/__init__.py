"""The UAS obstacle-avoidance workbench from Python: Gymnasium environments, the paper's test
protocols and trained policies — all run by the workbench's Rust code (``uas_workbench._native``).

This layer only adapts the Rust objects to Gymnasium's classes and numpy arrays::

    import uas_workbench, gymnasium as gym
    env = uas_workbench.make("static_circle", **{"reward.c_g": 0.01})   # or a TOML path
    env = gym.make("uas_workbench/MovingStochastic-v0")                  # registered ids
    envs = uas_workbench.make_vec("moving_stochastic", 256)              # one Rust call per step
    policy = uas_workbench.load_policy("experiments/trained/static_circle/seed1")
    summary = uas_workbench.evaluate("static_circle", policy)           # = eval_summary.json

Experiment names are looked up as ``workbench`` does: ``<experiments_dir>/<name>.toml``
(default ``experiments``, relative to the working directory), else the six built-in paper cases.
Overrides take the keys and validation of ``--set`` (dots as in ``reward.c_g``); a bad one
raises ``ValueError`` with the command line's message.
"""

from __future__ import annotations

import json
import math
import os
import secrets
from typing import Any, Callable, Iterable, Mapping

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _native
from .exported import ExportedPolicy, load_exported

__all__ = [
    "ENV_IDS",
    "ExportedPolicy",
    "Policy",
    "UasEnv",
    "UasVectorEnv",
    "available_experiments",
    "baselines",
    "builtin_experiments",
    "env_id",
    "evaluate",
    "export_policy",
    "load_experiment",
    "load_exported",
    "load_policy",
    "make",
    "make_vec",
    "parallel_env",
]

Experiment = _native.Experiment

INFO_KEYS = (
    "steps",
    "goal_distance_m",
    "separation_m",
    "min_separation_m",
    "conflict",
    "conflict_steps",
    "goal_reached",
    "path_length_m",
    "is_success",
)
"""Keys of every step's ``info``: the facts of the state after the step (``sim::StepInfo``).

``conflict``: this step's flown segment came closer than the separation standard to a hazard;
``conflict_steps``: such steps in the episode so far; ``separation_m``: distance to the nearest
hazard now; ``min_separation_m``: the smallest over the path flown so far; ``goal_reached``: the
ownship is in the goal region; ``is_success``: goal reached with no conflict step (the protocol's
success; Stable-Baselines3 reads this key at the end of an episode)."""


_MASK_KEYS = tuple("_" + k for k in INFO_KEYS)
assert tuple(_native.FLAG_ROWS[2:]) == ("conflict", "goal_reached", "is_success")
assert tuple(_native.FLOAT_ROWS) == ("goal_distance_m", "separation_m", "min_separation_m", "path_length_m")
assert tuple(_native.COUNT_ROWS) == ("steps", "conflict_steps")


def builtin_experiments() -> list[str]:
    """The six paper cases built into the library."""
    return list(_native.builtin_experiments())


def available_experiments(experiments_dir: str | os.PathLike | None = None) -> list[str]:
    """Every experiment name: the ``.toml`` files of ``experiments_dir`` and the built-in cases."""
    return list(_native.available_experiments(_dir(experiments_dir)))


def baselines() -> dict[str, str]:
    """The classical baselines (name → description) that :func:`evaluate` accepts by name."""
    return dict(_native.baselines())


def _dir(experiments_dir):
    return None if experiments_dir is None else os.fspath(experiments_dir)


def _toml(value: Any) -> str:
    """A Python value as the TOML literal ``--set`` parses."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        f = float(value)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return repr(f)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{json.dumps(str(k))} = {_toml(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {value!r} ({type(value).__name__}) as a TOML value")


def override_specs(set: Iterable[str] | Mapping[str, Any] | None = None, **overrides: Any) -> list[str]:
    """``--set`` specs (``"key=value"``) from ``set`` (raw ``"key=value"`` strings, as on the
    command line, or a mapping) followed by keyword overrides (``**{"reward.c_g": 0.01}``)."""
    specs: list[str] = []
    if isinstance(set, Mapping):
        specs += [f"{k}={_toml(v)}" for k, v in set.items()]
    elif set is not None:
        if isinstance(set, str):
            set = [set]
        specs += [str(s) for s in set]
    specs += [f"{k}={_toml(v)}" for k, v in overrides.items()]
    return specs


def load_experiment(
    experiment: str | os.PathLike | Experiment,
    *,
    experiments_dir: str | os.PathLike | None = None,
    set: Iterable[str] | Mapping[str, Any] | None = None,
    **overrides: Any,
) -> Experiment:
    """The validated experiment ``experiment`` (name or TOML path) with overrides applied."""
    if isinstance(experiment, Experiment):
        if set or overrides:
            raise ValueError("overrides apply to an experiment name or path, not to a loaded Experiment")
        return experiment
    return _native.load_experiment(
        os.fspath(experiment), override_specs(set, **overrides), _dir(experiments_dir)
    )


def env_id(name: str) -> str:
    """The registered Gymnasium id of an experiment: ``moving_stochastic`` →
    ``uas_workbench/MovingStochastic-v0``."""
    return "uas_workbench/" + "".join(p.capitalize() for p in name.split("_") if p) + "-v0"


def _spaces(exp: Experiment) -> tuple[spaces.Box, spaces.Box]:
    obs = spaces.Box(-np.inf, np.inf, (exp.observation_dim,), np.float32)
    act = spaces.Box(-1.0, 1.0, (exp.action_dim,), np.float32)
    return obs, act


def _random_seed() -> int:
    return secrets.randbits(63)


class UasEnv(gym.Env):
    """One environment of an experiment: the workbench's ``UasEnv`` under its time limit.

    Observations are float32 vectors (``experiment.observation_components`` names them);
    actions float32 in [-1, 1] (heading change, then speed where the experiment controls it),
    clipped by the environment. Episodes are truncated at ``episode.max_steps`` inside Rust,
    so no Gymnasium ``TimeLimit`` is needed. ``reset(seed=s)`` reseeds the environment's
    generator as Gymnasium does (the same seed gives the same episode); ``reset()`` continues
    its stream; the first ``reset()`` without a seed draws one at random.
    ``reset(options={"start": (x, y)})`` starts the ownship at a fixed point (m), as the static
    protocols do. ``info`` carries :data:`INFO_KEYS`.

    ``randomize=True`` (the default) draws a randomised experiment's distributions at every
    reset, as ``workbench run``'s training environments do, at their full width until
    :meth:`set_training_progress` (the curriculum) says otherwise; ``randomize=False`` flies
    the nominal scenario, what the validation and test protocols fly. An experiment without
    distributions draws nothing either way.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        experiment: str | os.PathLike | Experiment = "moving_stochastic",
        *,
        experiments_dir: str | os.PathLike | None = None,
        set: Iterable[str] | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        randomize: bool = True,
        **overrides: Any,
    ):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode {render_mode!r} is not supported: use None or one of "
                f"{self.metadata['render_modes']} (frames of the airspace); `workbench eval` "
                "writes rerun recordings"
            )
        self.render_mode = render_mode
        self.experiment = load_experiment(
            experiment, experiments_dir=experiments_dir, set=set, **overrides
        )
        self.observation_space, self.action_space = _spaces(self.experiment)
        self._obs_dim = self.experiment.observation_dim
        self._env = _native.Env(self.experiment, 0, bool(randomize))
        self._seeded = False
        kwargs: dict[str, Any] = {
            "experiment": experiment if isinstance(experiment, Experiment) else os.fspath(experiment),
            "randomize": bool(randomize),
        }
        if experiments_dir is not None:
            kwargs["experiments_dir"] = os.fspath(experiments_dir)
        if set is not None:
            kwargs["set"] = set
        kwargs.update(overrides)
        self.spec = EnvSpec(
            id=env_id(self.experiment.name),
            entry_point="uas_workbench:UasEnv",
            vector_entry_point="uas_workbench:UasVectorEnv",
            kwargs=kwargs,
            disable_env_checker=False,
        )

    def set_training_progress(self, progress: float) -> None:
        """Training's progress in [0, 1] (steps done over the budget): the curriculum's width
        of the distributions from the next reset on (``[curriculum]`` in the experiment file;
        without one the full width)."""
        self._env.set_training_progress(float(progress))

    def render(self):
        """With ``render_mode="rgb_array"``: the episode so far as an RGB frame
        ``(height, width, 3)`` uint8 — the airspace, every track, the aircraft and the
        separation rings, drawn by the workbench's figure code (what
        ``gymnasium.wrappers.RecordVideo`` records). ``None`` without a render mode."""
        if self.render_mode != "rgb_array":
            return None
        h, w, data = self._env.render()
        return np.frombuffer(data, dtype=np.uint8).reshape(h, w, 3).copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            seed = _random_seed()
        self._seeded = True
        start = None
        if options and options.get("start") is not None:
            x, y = options["start"]
            start = (float(x), float(y))
        obs = np.empty(self._obs_dim, np.float32)
        info = self._env.reset(obs, seed, start)
        return obs, info

    def step(self, action):
        if not self._seeded:
            raise gym.error.ResetNeeded("call reset() before step()")
        obs = np.empty(self._obs_dim, np.float32)
        reward, terminated, truncated, info = self._env.step(
            np.asarray(action, dtype=np.float32), obs
        )
        return obs, reward, terminated, truncated, info

    def state(self) -> dict[str, Any]:
        """The ground truth now: ``position_m``, ``start_m``, ``goal_m``, ``heading_rad``,
        ``speed_mps``, ``intruders`` as ``(x, y, vx, vy)``."""
        return self._env.state()


class UasVectorEnv(VectorEnv):
    """``num_envs`` environments of an experiment stepped in one Rust call.

    ``step(actions)`` takes float32 ``(num_envs, action_dim)`` and returns observations float32
    ``(num_envs, observation_dim)``, rewards float32, terminated / truncated bool and ``info``
    as Gymnasium vector envs do: one array per key of :data:`INFO_KEYS` plus its ``_key`` mask.

    Autoreset is Gymnasium 1.x's default, ``AutoresetMode.NEXT_STEP``: the step that ends an
    episode returns its last observation with terminated or truncated set; the *next* ``step``
    resets that environment (its action is ignored) and returns the first observation of the
    new episode with reward 0, terminated and truncated False and the reset's info. This equals
    ``gymnasium.vector.SyncVectorEnv`` over :class:`UasEnv` (tested).

    ``reset(seed=s)`` seeds environment ``i`` with ``s + i`` (a list gives one seed per
    environment); ``options={"reset_mask": mask}`` resets only where ``mask`` is true.
    ``randomize`` and :meth:`set_training_progress` are :class:`UasEnv`'s, for every environment.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        experiment: str | os.PathLike | Experiment = "moving_stochastic",
        num_envs: int = 1,
        *,
        experiments_dir: str | os.PathLike | None = None,
        set: Iterable[str] | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        randomize: bool = True,
        **overrides: Any,
    ):
        if render_mode is not None:
            raise ValueError(
                f"render_mode {render_mode!r} is not supported by the vector environment: use "
                "None (UasEnv renders rgb_array frames)"
            )
        self.experiment = load_experiment(
            experiment, experiments_dir=experiments_dir, set=set, **overrides
        )
        self.num_envs = int(num_envs)
        self._env = _native.VecEnv(self.experiment, self.num_envs, bool(randomize))
        self.single_observation_space, self.single_action_space = _spaces(self.experiment)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._obs_dim = self.experiment.observation_dim
        self._seeded = np.zeros(self.num_envs, dtype=bool)
        self._ready = False
        mask = np.ones(self.num_envs, dtype=np.bool_)
        mask.flags.writeable = False
        self._masks = dict.fromkeys(_MASK_KEYS, mask)
        self.render_mode = None

    def set_training_progress(self, progress: float) -> None:
        """:meth:`UasEnv.set_training_progress` for every environment."""
        self._env.set_training_progress(float(progress))

    def _buffers(self):
        n = self.num_envs
        return (
            np.empty((n, self._obs_dim), np.float32),
            np.empty((5, n), np.uint8),
            np.empty((4, n), np.float64),
            np.empty((2, n), np.int64),
        )

    def _info(self, b, floats, counts) -> dict[str, np.ndarray]:
        # The rows of the native buffers (`_native.FLAG_ROWS`, `FLOAT_ROWS`, `COUNT_ROWS`), in
        # INFO_KEYS order. Every key is present for every environment: its `_key` mask is one
        # read-only all-true array, shared.
        info = dict(
            zip(
                INFO_KEYS,
                (counts[0], floats[0], floats[1], floats[2], b[2], counts[1], b[3], floats[3], b[4]),
            )
        )
        info.update(self._masks)
        return info

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)):
            super().reset(seed=int(seed))
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = [None if s is None else int(s) for s in seed]
            if len(seeds) != n:
                raise ValueError(f"{len(seeds)} seeds for {n} environments")
        mask = None
        if options and options.get("reset_mask") is not None:
            mask = np.asarray(options["reset_mask"], dtype=bool)
            if mask.shape != (n,):
                raise ValueError(f"reset_mask must have shape ({n},)")
        for i in range(n):
            if mask is not None and not mask[i]:
                continue
            if seeds[i] is None and not self._seeded[i]:
                seeds[i] = _random_seed()
            self._seeded[i] = True
        self._ready = bool(self._seeded.all())
        obs, flags, floats, counts = self._buffers()
        self._env.reset(seeds, obs, flags, floats, counts, None if mask is None else mask.tolist())
        return obs, self._info(flags.view(np.bool_), floats, counts)

    def step(self, actions):
        if not self._ready:
            raise gym.error.ResetNeeded("call reset() before step()")
        obs, flags, floats, counts = self._buffers()
        rewards = np.empty(self.num_envs, np.float32)
        self._env.step(np.asarray(actions, dtype=np.float32), obs, rewards, flags, floats, counts)
        b = flags.view(np.bool_)
        return obs, rewards, b[0], b[1], self._info(b, floats, counts)


def make(
    experiment: str | os.PathLike | Experiment = "moving_stochastic",
    *,
    experiments_dir: str | os.PathLike | None = None,
    set: Iterable[str] | Mapping[str, Any] | None = None,
    randomize: bool = True,
    **overrides: Any,
) -> UasEnv:
    """A :class:`UasEnv` for an experiment name or TOML path, with ``--set`` overrides:
    ``make("static_circle", **{"reward.c_g": 0.01})`` or ``set=["reward.c_g=0.01"]``."""
    return UasEnv(
        experiment, experiments_dir=experiments_dir, set=set, randomize=randomize, **overrides
    )


def make_vec(
    experiment: str | os.PathLike | Experiment = "moving_stochastic",
    num_envs: int = 1,
    *,
    experiments_dir: str | os.PathLike | None = None,
    set: Iterable[str] | Mapping[str, Any] | None = None,
    randomize: bool = True,
    **overrides: Any,
) -> UasVectorEnv:
    """A :class:`UasVectorEnv` of ``num_envs`` environments (next-step autoreset)."""
    return UasVectorEnv(
        experiment,
        num_envs,
        experiments_dir=experiments_dir,
        set=set,
        randomize=randomize,
        **overrides,
    )


class Policy:
    """A trained PPO policy (observation normaliser + actor), run by the same Rust code as
    ``workbench eval``. ``act(obs)`` takes one observation ``(obs_dim,)`` or a batch
    ``(n, obs_dim)`` and returns the deterministic (mean) action, float32, before the
    environment's clipping to [-1, 1]. A ``Policy`` is also a callable ``obs → action``."""

    def __init__(self, native: _native.Policy):
        self._native = native
        self.obs_dim: int = native.obs_dim
        self.act_dim: int = native.act_dim
        self.experiment: str = native.experiment
        self.source: str = native.source
        self.name: str = native.name

    def act(self, obs) -> np.ndarray:
        x = np.ascontiguousarray(obs, dtype=np.float32)
        if x.shape[-1:] != (self.obs_dim,) or x.ndim > 2:
            raise ValueError(f"obs must have shape ({self.obs_dim},) or (n, {self.obs_dim}), not {x.shape}")
        out = np.empty((1 if x.ndim == 1 else x.shape[0], self.act_dim), np.float32)
        self._native.act(x, out)
        return out[0] if x.ndim == 1 else out

    __call__ = act

    def __repr__(self) -> str:
        return f"Policy({self.source!r}, experiment={self.experiment!r})"


def load_policy(run: str | os.PathLike) -> Policy:
    """The trained policy of a run directory (its ``checkpoint.ckpt``) or of a checkpoint file
    in one (e.g. ``best.ckpt``): ``load_policy("experiments/trained/static_circle/seed1")``."""
    return Policy(_native.load_policy(os.fspath(run)))


def _callable_adapter(policy: Callable[[np.ndarray], Any]):
    def call(buf: bytearray) -> np.ndarray:
        action = policy(np.frombuffer(buf, dtype=np.float32))
        return np.ascontiguousarray(action, dtype=np.float32).reshape(-1)

    return call


def evaluate(
    experiment: str | os.PathLike | Experiment,
    policy: Policy | str | os.PathLike | Callable[[np.ndarray], Any],
    *,
    name: str | None = None,
    experiments_dir: str | os.PathLike | None = None,
    set: Iterable[str] | Mapping[str, Any] | None = None,
    **overrides: Any,
) -> dict[str, Any]:
    """Runs the experiment's test protocol (the paper's 160 boundary starts, or its seeded
    episodes) with ``policy`` and returns the summary ``workbench eval`` writes to
    ``eval_summary.json`` (same fields, same values).

    ``policy``: a :class:`Policy` (flown in Rust, with the protocol's sampled actions where the
    experiment asks for them); a baseline name (``"straight"``, ``"velocity_obstacle"``) or a
    run directory / checkpoint path, as ``workbench eval --policy``; or any callable
    ``obs (float32 numpy array) → action``, called once per step (it always acts as given:
    a protocol with ``actions = "sampled"`` samples only for a :class:`Policy`). ``name``
    renames the policy in the summary (a callable is ``python (<its name>)`` by default).
    """
    exp = load_experiment(experiment, experiments_dir=experiments_dir, set=set, **overrides)
    if isinstance(policy, Policy):
        text = _native.evaluate(exp, policy._native, False, name)
    elif isinstance(policy, (str, os.PathLike)):
        text = _native.evaluate(exp, os.fspath(policy), False, name)
    elif callable(policy):
        label = name or f"python ({getattr(policy, '__name__', type(policy).__name__)})"
        text = _native.evaluate(exp, _callable_adapter(policy), True, label)
    else:
        raise TypeError(f"policy must be a Policy, a baseline name or path, or a callable, not {type(policy).__name__}")
    return json.loads(text)


def export_policy(run: str | os.PathLike, out: str | os.PathLike) -> tuple[str, str]:
    """``workbench export``: writes ``policy.safetensors`` and ``policy.json`` for the policy of
    ``run`` into ``out``; returns their paths. :func:`load_exported` reads them with numpy."""
    return tuple(_native.export_policy(os.fspath(run), os.fspath(out)))


ENV_IDS: dict[str, str] = {}
"""Registered Gymnasium id → experiment name, for the built-in paper cases."""

for _name in _native.builtin_experiments():
    _id = env_id(_name)
    ENV_IDS[_id] = _name
    if _id not in gym.registry:
        gym.register(
            id=_id,
            entry_point="uas_workbench:UasEnv",
            vector_entry_point="uas_workbench:UasVectorEnv",
            kwargs={"experiment": _name},
        )


def parallel_env(experiment="multi_circle_8", **kwargs):
    """A multi-agent scenario (``[[aircraft]]``) as a PettingZoo ``ParallelEnv``
    (:class:`uas_workbench.multi.UasParallelEnv`; needs ``pettingzoo``)."""
    from .multi import parallel_env as make_parallel

    return make_parallel(experiment, **kwargs)
