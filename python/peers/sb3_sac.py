"""Stable-Baselines3's SAC on the workbench's own environment, the peer that
`workbench bench train --set 'algorithm.kind="sac"'` is measured against (not part of the
test suite; docs/src/design/performance.md gives the figures and the command).

The settings are the workbench's SAC benchmark's: one environment, train frequency 1, one
gradient step per env step, learning starts 1,000, batch 256, 2×256 ReLU networks (SB3's
default for SAC), torch on two threads. The environment is `uas_workbench`'s Gymnasium
binding of the experiment, so both sides step the same Rust simulation and the gap is in the
learner. The throughput is measured after learning starts, over `--steps` env steps.

    python python/peers/sb3_sac.py --experiment moving_stochastic --steps 3000
"""

import argparse
import json
import time

import gymnasium as gym
import torch
import uas_workbench  # noqa: F401  (registers uas_workbench/*-v0)
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback


class Clock(BaseCallback):
    """Env steps and wall time at the first step after learning starts, and at the end."""

    def __init__(self, learning_starts):
        super().__init__()
        self.learning_starts = learning_starts
        self.start = None

    def _on_step(self):
        if self.start is None and self.num_timesteps > self.learning_starts:
            self.start = (self.num_timesteps, time.perf_counter())
        return True


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--experiment", default="moving_stochastic")
    ap.add_argument("--steps", type=int, default=3000, help="env steps measured after learning starts")
    ap.add_argument("--learning-starts", type=int, default=1000)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    env = gym.make(uas_workbench.env_id(args.experiment))
    model = SAC(
        "MlpPolicy",
        env,
        learning_starts=args.learning_starts,
        batch_size=256,
        train_freq=1,
        gradient_steps=1,
        policy_kwargs=dict(net_arch=[256, 256]),
        seed=args.seed,
        device="cpu",
        verbose=0,
    )
    clock = Clock(args.learning_starts)
    model.learn(total_timesteps=args.learning_starts + args.steps, callback=clock)
    end = (model.num_timesteps, time.perf_counter())
    steps = end[0] - clock.start[0]
    seconds = end[1] - clock.start[1]
    print(
        json.dumps(
            {
                "peer": "stable-baselines3 SAC",
                "sb3": __import__("stable_baselines3").__version__,
                "torch": torch.__version__,
                "threads": torch.get_num_threads(),
                "experiment": args.experiment,
                "env_steps": steps,
                "seconds": round(seconds, 3),
                "env_steps_per_s": round(steps / seconds, 1),
                "ms_per_gradient_step": round(1e3 * seconds / steps, 3),
            }
        )
    )


if __name__ == "__main__":
    main()
