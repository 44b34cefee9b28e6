"""Environment steps per second from Python: one environment (``uas_workbench.make``, and
through ``gymnasium.make`` with its wrappers) and the vector environment (N environments per
Rust call). Constant zero action (fly on the initial heading, at the goal, as the Rust
``workbench bench env`` flies ``straight``); finished episodes reset as a user loop would.

    python python/bench.py                          # every paper case, single and x256
    python python/bench.py --experiment moving_stochastic --num-envs 16 256 --seconds 3
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import uas_workbench


def bench_single(env, seconds: float) -> float:
    """Seconds per step of a Python loop over ``env`` (reset on episode end)."""
    action = np.zeros(env.action_space.shape, np.float32)
    env.reset(seed=0)
    steps = 0
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        for _ in range(1000):
            _, _, term, trunc, _ = env.step(action)
            if term or trunc:
                env.reset()
        steps += 1000
        now = time.perf_counter()
        if now >= deadline:
            return (now - t0) / steps


def bench_vector(envs, seconds: float) -> float:
    """Seconds per environment step of ``envs.step`` (next-step autoreset inside)."""
    actions = np.zeros(envs.action_space.shape, np.float32)
    envs.reset(seed=0)
    calls = 0
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        for _ in range(20):
            envs.step(actions)
        calls += 20
        now = time.perf_counter()
        if now >= deadline:
            return (now - t0) / (calls * envs.num_envs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--experiment", action="append", help="experiment (repeatable; default: the six paper cases)")
    ap.add_argument("--num-envs", type=int, nargs="+", default=[256], help="vector sizes (default 256)")
    ap.add_argument("--seconds", type=float, default=2.0, help="seconds per measurement (default 2)")
    args = ap.parse_args()
    names = args.experiment or uas_workbench.builtin_experiments()
    cols = ["experiment", "make() µs/step", "gym.make() µs/step"] + [f"vector x{n} µs/step" for n in args.num_envs]
    print(" | ".join(cols))
    for name in names:
        row = [name]
        row.append(bench_single(uas_workbench.make(name), args.seconds))
        row.append(bench_single(gym.make(uas_workbench.env_id(name)) if name in uas_workbench.builtin_experiments()
                                else gym.make(uas_workbench.make(name).spec), args.seconds))
        for n in args.num_envs:
            row.append(bench_vector(uas_workbench.make_vec(name, n), args.seconds))
        cells = [row[0]] + [f"{1e6 * s:.3f} ({1 / s / 1e6:.2f} M/s)" for s in row[1:]]
        print(" | ".join(cells), flush=True)


if __name__ == "__main__":
    main()
