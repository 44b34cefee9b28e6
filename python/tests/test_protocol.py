"""The protocols from Python give `workbench eval`'s summaries: baselines by name, the shipped
policies loaded in Python, and Python callables."""

from __future__ import annotations

import json

import numpy as np
import pytest

import uas_workbench
from conftest import EXPERIMENTS


def _cli_summary(workbench, tmp_path, *args):
    out = tmp_path / "eval"
    workbench("eval", *args, "--out", str(out))
    return json.loads((out / "eval_summary.json").read_text())


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_straight_baseline_matches_cli(name, workbench, tmp_path):
    cli = _cli_summary(workbench, tmp_path, name, "--policy", "straight")
    py = uas_workbench.evaluate(name, "straight")
    assert py["successes"] == cli["successes"]
    assert py == cli


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_shipped_policy_matches_cli(name, workbench, tmp_path):
    cli = _cli_summary(workbench, tmp_path, name)  # the shipped policy, seed 1
    run = f"experiments/trained/{name}/seed1"
    policy = uas_workbench.load_policy(run)
    assert cli["policy"] == policy.name == f"ppo ({run})"
    assert uas_workbench.evaluate(name, policy) == cli
    if uas_workbench.load_experiment(name).evaluation_actions == "mean":
        # The same protocol with the policy called from Python at every step.
        steps = 0

        def act(obs):
            nonlocal steps
            steps += 1
            return policy.act(obs)

        assert uas_workbench.evaluate(name, act, name=policy.name) == cli
        assert steps == sum(e["steps"] for e in cli["per_episode"])


def test_callable_policy_and_its_errors():
    s = uas_workbench.evaluate("static_circle", lambda obs: np.zeros(1), **{"evaluation.protocol.spacing_m": 1000})
    assert s["episodes"] == 16 and s["policy"] == "python (<lambda>)"

    class Boom(RuntimeError):
        pass

    calls = 0

    def bad(obs):
        nonlocal calls
        calls += 1
        if calls == 50:
            raise Boom("policy failed")
        return np.zeros(1)

    with pytest.raises(Boom, match="policy failed"):
        uas_workbench.evaluate("static_circle", bad)
    assert calls == 50
    with pytest.raises(ValueError, match="the policy's action has 2 values, expected 1"):
        uas_workbench.evaluate("static_circle", lambda obs: [0.0, 0.0])


def test_policy_by_path_and_bad_policies(tmp_path):
    s = uas_workbench.evaluate("static_circle", "experiments/trained/static_circle/seed2/best.ckpt")
    assert s["policy"] == "ppo (experiments/trained/static_circle/seed2/best.ckpt)"
    with pytest.raises(ValueError, match="unknown policy `nope`"):
        uas_workbench.evaluate("static_circle", "nope")
    # Another experiment of the same layout takes it, with a warning; another layout not.
    with pytest.warns(UserWarning, match="trained on `static_rect`, evaluated on `static_circle`"):
        uas_workbench.evaluate("static_circle", uas_workbench.load_policy("experiments/trained/static_rect/seed1"))
    with pytest.raises(ValueError, match="trained on experiment `static_rect`"):
        uas_workbench.evaluate("moving_stochastic", uas_workbench.load_policy("experiments/trained/static_rect/seed1"))
