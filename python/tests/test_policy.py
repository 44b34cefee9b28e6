"""Trained policies from Python: `load_policy` (the Rust policy) and `workbench export`
(safetensors + JSON) read back with numpy."""

from __future__ import annotations

import json

import numpy as np
import pytest

import uas_workbench
from conftest import EXPERIMENTS


def _observations(name, policy, n=400):
    """Observations the policy meets: its own flights from a few seeds."""
    env = uas_workbench.make(name)
    obs, _ = env.reset(seed=0)
    rows = []
    for _ in range(n):
        rows.append(obs)
        obs, _, term, trunc, _ = env.step(policy.act(obs))
        if term or trunc:
            obs, _ = env.reset()
    return np.stack(rows)


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_load_policy_batches_and_shapes(name):
    policy = uas_workbench.load_policy(f"experiments/trained/{name}/seed1")
    assert policy.experiment == name
    obs = _observations(name, policy, 200)
    batch = policy.act(obs)
    assert batch.dtype == np.float32 and batch.shape == (len(obs), policy.act_dim)
    assert np.array_equal(batch, np.stack([policy.act(o) for o in obs]))
    with pytest.raises(ValueError):
        policy.act(np.zeros(policy.obs_dim + 1, np.float32))


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_export_round_trip(name, workbench, tmp_path):
    run = f"experiments/trained/{name}/seed1"
    workbench("export", run, "--out", str(tmp_path / "cli"))
    exported = uas_workbench.load_exported(tmp_path / "cli")
    policy = uas_workbench.load_policy(run)
    obs = _observations(name, policy)
    rust = policy.act(obs)
    numpy_ = exported.act(obs)
    assert np.array_equal(rust, numpy_)  # bit for bit
    assert np.array_equal(exported.act(obs[3]), rust[3])
    # Plain float64 matrix products and np.tanh, as any framework computes the network.
    assert np.allclose(exported.act_reference(obs), rust, rtol=1e-6, atol=1e-6)

    desc = json.loads((tmp_path / "cli" / "policy.json").read_text())
    assert desc["experiment"] == name and desc["observation"]["dim"] == policy.obs_dim
    assert desc["action"]["dim"] == policy.act_dim
    assert len(desc["observation"]["components"]) == policy.obs_dim
    assert [l["activation"] for l in desc["actor"]["layers"]] == ["tanh", "tanh", "none"]

    # The reference reader of the format reads the same tensors, PyTorch layout [out, in].
    from safetensors.numpy import load_file

    reference = load_file(tmp_path / "cli" / "policy.safetensors")
    ours = uas_workbench.exported.read_safetensors(tmp_path / "cli" / "policy.safetensors")
    assert reference.keys() == ours.keys()
    assert all(np.array_equal(reference[k], ours[k]) and reference[k].dtype == np.float32 for k in ours)
    assert reference["actor.0.weight"].shape == (64, policy.obs_dim)
    assert reference["actor.4.weight"].shape == (policy.act_dim, 64)
    assert reference["log_std"].shape == (policy.act_dim,)
    assert exported.value(obs).shape == (len(obs),)

    if uas_workbench.load_experiment(name).evaluation_actions == "mean":
        # The exported files alone fly the protocol as the Rust policy does.
        assert uas_workbench.evaluate(name, exported.act, name=policy.name) == uas_workbench.evaluate(name, policy)

    # The Python entry point writes the same files.
    uas_workbench.export_policy(run, tmp_path / "py")
    for f in ("policy.safetensors", "policy.json"):
        assert (tmp_path / "py" / f).read_bytes() == (tmp_path / "cli" / f).read_bytes()


def test_export_refuses_what_is_not_a_run(workbench, tmp_path):
    p = workbench("export", str(tmp_path), "--out", str(tmp_path / "x"), check=False)
    assert p.returncode == 2 and "not a trained run" in p.stderr
    with pytest.raises(ValueError, match="not a trained run"):
        uas_workbench.load_policy(str(tmp_path))


@pytest.mark.parametrize(
    "shape, activations",
    [
        ("network.hidden=[64, 64, 64]", ["tanh", "tanh", "tanh", "none"]),
        ('network.activation="relu"', ["relu", "relu", "none"]),
    ],
)
def test_other_network_shapes_train_evaluate_export_and_load(shape, activations, workbench, tmp_path):
    # Through the CLI: a short run of another shape (burn's autodiff path), its evaluation,
    # its export; then the Rust policy and the numpy reader agree bit for bit in Python.
    run = tmp_path / "run"
    short = ["ppo.num_envs=4", "ppo.num_steps=128", "ppo.num_minibatches=2", "ppo.update_epochs=1"]
    sets = [a for s in [shape, *short, "run.eval_every=0"] for a in ("--set", s)]
    workbench("run", "static_circle", "--steps", "1024", "--out", str(run), *sets)
    summary = json.loads((run / "eval_summary.json").read_text())
    assert summary["episodes"] == 160
    workbench("export", str(run), "--out", str(tmp_path / "x"))
    desc = json.loads((tmp_path / "x" / "policy.json").read_text())
    assert [l["activation"] for l in desc["actor"]["layers"]] == activations
    exported = uas_workbench.load_exported(tmp_path / "x")
    policy = uas_workbench.load_policy(str(run))
    obs = _observations("static_circle", policy, 200)
    assert np.array_equal(exported.act(obs), policy.act(obs))
    assert np.allclose(exported.act_reference(obs), policy.act(obs), rtol=1e-5, atol=1e-5)
    # Its evaluation from Python is the CLI's.
    assert uas_workbench.evaluate("static_circle", policy)["successes"] == summary["successes"]


@pytest.mark.parametrize(
    "algorithm, sets, squash",
    [
        (
            "sac",
            ['algorithm.kind="sac"', "network.hidden=[32, 32]", "algorithm.sac.batch_size=64",
             "algorithm.sac.iteration_steps=200"],
            "tanh",
        ),
        (
            "ppo_lagrangian",
            ['algorithm.kind="ppo_lagrangian"', "reward.conflict=0", "ppo.num_envs=4", "ppo.num_steps=128",
             "ppo.num_minibatches=2", "ppo.update_epochs=1"],
            "none",
        ),
    ],
)
def test_other_algorithms_train_export_and_load(algorithm, sets, squash, workbench, tmp_path):
    # SAC and PPO-Lagrangian through the CLI: a short run, its export, the Rust policy and
    # the numpy reader of the export in agreement, and the same evaluation from Python.
    run = tmp_path / "run"
    args = [a for s in [*sets, "run.eval_every=0"] for a in ("--set", s)]
    workbench("run", "static_circle", "--steps", "1200", "--out", str(run), *args)
    summary = json.loads((run / "eval_summary.json").read_text())
    workbench("export", str(run), "--out", str(tmp_path / "x"))
    desc = json.loads((tmp_path / "x" / "policy.json").read_text())
    assert desc["algorithm"] == algorithm
    assert desc["action"]["squash"] == squash
    assert (desc.get("critic2") is not None) == (algorithm == "sac")
    assert (desc.get("cost_critic") is not None) == (algorithm == "ppo_lagrangian")
    exported = uas_workbench.load_exported(tmp_path / "x")
    policy = uas_workbench.load_policy(str(run))
    obs = _observations("static_circle", policy, 200)
    if squash == "tanh":
        # numpy's float32 tanh and the Rust policy's (libm's) may differ in the last bit.
        assert np.allclose(exported.act(obs), policy.act(obs), rtol=1e-6, atol=1e-7)
    else:
        assert np.array_equal(exported.act(obs), policy.act(obs))
    assert np.allclose(exported.act_reference(obs), policy.act(obs), rtol=1e-5, atol=1e-5)
    assert np.all(np.abs(policy.act(obs)) <= 1.0)
    assert uas_workbench.evaluate("static_circle", policy)["successes"] == summary["successes"]


@pytest.mark.parametrize(
    "stages",
    [
        ['ppo.intruder_slots="nearest_first"'],
        ['ppo.intruder_features="closest_approach"'],
        ['ppo.intruder_slots="nearest_first"', 'ppo.intruder_features="closest_approach"'],
        ['ppo.intruder_slots="most_urgent_first"'],
        ['ppo.intruder_slots="most_urgent_first"', 'ppo.intruder_features="closest_approach"'],
    ],
)
def test_the_slot_stages_export_and_the_numpy_reader_applies_them(stages, workbench, tmp_path):
    # A short moving_stochastic run whose policy sorts its intruder slots nearest first and/or
    # reads closest approaches in them: the export names each stage, the numpy reader applies
    # it (bit for bit with the Rust policy), and a sorting policy gives the same action
    # whatever order the observation lists the intruders in.
    run = tmp_path / "run"
    short = ["ppo.num_envs=4", "ppo.num_steps=128", "ppo.num_minibatches=2", "ppo.update_epochs=1"]
    sets = [a for s in [*stages, *short, "run.eval_every=0"] for a in ("--set", s)]
    workbench("run", "moving_stochastic", "--steps", "1024", "--out", str(run), *sets)
    workbench("export", str(run), "--out", str(tmp_path / "x"))
    desc = json.loads((tmp_path / "x" / "policy.json").read_text())
    assert desc["format_version"] == 3
    urgent = any("most_urgent_first" in s for s in stages)
    sorts = urgent or any("nearest_first" in s for s in stages)
    cpa = any("closest_approach" in s for s in stages)
    assert ("intruder_sort" in desc) == sorts and ("intruder_closest_approach" in desc) == cpa
    names = desc["observation"]["components"]
    if sorts:
        sort = desc["intruder_sort"]
        assert (sort["start"], sort["width"], sort["count"]) == (5, 7, 3)
        assert names[5 + sort["key"]] == "intruder0.d"
        assert ("urgency" in sort) == urgent
        if urgent:
            u = sort["urgency"]
            assert (u["separation_m"], u["horizon_s"], u["position_scale_m"], u["velocity_scale_mps"]) == (
                150.0,
                120.0,
                2000.0,
                40.0,
            )
            assert names[5 + u["position"]] == "intruder0.p_x" and names[5 + u["vref"]] == "intruder0.vref_x"
    if cpa:
        c = desc["intruder_closest_approach"]
        assert (c["start"], c["width"], c["count"], c["horizon_s"]) == (5, 7, 3, 120.0)
        assert names[5 + c["position"]] == "intruder0.p_x" and names[5 + c["vref"]] == "intruder0.vref_x"
        assert (c["position_scale_m"], c["velocity_scale_mps"]) == (2000.0, 40.0)
    exported = uas_workbench.load_exported(tmp_path / "x")
    policy = uas_workbench.load_policy(str(run))
    obs = _observations("moving_stochastic", policy, 200)
    rust = policy.act(obs)
    assert np.array_equal(exported.act(obs), rust)
    assert np.array_equal(exported.act(obs[7]), rust[7])
    slots = obs[:, 5:].reshape(len(obs), 3, 7)
    if cpa:
        # The closest approach of each slot, from its position and Vref in metres.
        staged = exported.closest_approaches(obs)[:, 5:].reshape(len(obs), 3, 7)
        r, u = slots[:, :, 0:2].astype(np.float64) * 2000.0, slots[:, :, 5:7].astype(np.float64) * 40.0
        t = np.clip(np.sum(r * u, axis=2) / np.sum(u * u, axis=2), 0.0, 120.0)
        miss = np.linalg.norm(r - u * t[:, :, None], axis=2)
        assert np.allclose(staged[:, :, 5] * 120.0, t, atol=1e-3)
        assert np.allclose(staged[:, :, 6] * 2000.0, miss, atol=1e-2)
        assert np.array_equal(staged[:, :, :5], slots[:, :, :5])
    if sorts:
        for order in ([1, 0, 2], [2, 1, 0], [1, 2, 0]):
            listed = np.concatenate([obs[:, :5], slots[:, order].reshape(len(obs), 21)], axis=1)
            assert np.array_equal(policy.act(listed), rust), order
            assert np.array_equal(exported.act(listed), rust), order
    if sorts and not urgent:
        # The nearest comes first.
        d = exported.sort_slots(obs)[:, 5:].reshape(len(obs), 3, 7)[:, :, 4]
        assert np.all(np.diff(d, axis=1) >= 0)
    if urgent:
        # The soonest loss of separation comes first (within 120 s; the rest nearest first),
        # each slot's time from its position and Vref by the quadratic's smaller root.
        staged = exported.sort_slots(obs)[:, 5:].reshape(len(obs), 3, 7)
        r, u = staged[:, :, 0:2].astype(np.float64) * 2000.0, staged[:, :, 5:7].astype(np.float64) * 40.0
        t = np.full((len(obs), 3), np.inf)
        for i in range(len(obs)):
            for j in range(3):
                a, b, c = u[i, j] @ u[i, j], -2.0 * (r[i, j] @ u[i, j]), r[i, j] @ r[i, j] - 150.0**2
                roots = [] if a == 0.0 else np.roots([a, b, c])
                ahead = [x.real for x in np.atleast_1d(roots) if abs(x.imag) < 1e-9 and x.real >= 0.0]
                t[i, j] = 0.0 if c <= 0.0 else (min(ahead) if ahead else np.inf)
        soon = t <= 120.0
        assert np.any(soon) and not np.all(soon), "the observations hold both kinds of slot"
        for i in range(len(obs)):
            n = int(soon[i].sum())
            assert np.all(soon[i, :n]) and not np.any(soon[i, n:]), i
            assert np.all(np.diff(t[i, :n]) >= -1e-6), (i, t[i])
            assert np.all(np.diff(staged[i, n:, 4]) >= 0), i
    # A policy that does not sort reads another order as other airspace.
    plain = uas_workbench.load_policy("experiments/trained/moving_stochastic/seed1")
    swapped = np.concatenate([obs[:, :5], slots[:, [1, 0, 2]].reshape(len(obs), 21)], axis=1)
    assert not np.array_equal(plain.act(swapped), plain.act(obs))
