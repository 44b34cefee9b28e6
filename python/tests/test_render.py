"""Render modes: ``render_mode="rgb_array"`` frames of the airspace drawn by the figure code,
the way Gymnasium's wrappers and Stable-Baselines3's ``make_vec_env`` ask for them."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import uas_workbench

# The figures' ownship blue (`app::figures::map::OWN_BLUE`) and the page's white.
WHITE = np.array([255, 255, 255], np.uint8)


def _blue_pixels(frame):
    r, g, b = (frame[..., k].astype(int) for k in range(3))
    return int(((b > 150) & (r < 120) & (b - r > 80)).sum())


def test_rgb_array_frames_show_the_flight_as_it_goes():
    env = uas_workbench.make("moving_stochastic", render_mode="rgb_array")
    assert env.render_mode == "rgb_array" and "rgb_array" in env.metadata["render_modes"]
    env.reset(seed=3)
    first = env.render()
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    assert first.shape[0] > 200 and first.shape[1] > 200
    # A white page with the airspace drawn on it: the ownship (blue) is there.
    assert (first == WHITE).all(axis=2).mean() > 0.3
    assert _blue_pixels(first) > 20
    for _ in range(40):
        env.step(np.zeros(1, np.float32))
    later = env.render()
    assert later.shape == first.shape
    # Its track grew: more of the ownship's blue, and the frames differ.
    assert _blue_pixels(later) > _blue_pixels(first)
    assert (later != first).any()
    # The same episode renders the same frame.
    again = uas_workbench.make("moving_stochastic", render_mode="rgb_array")
    again.reset(seed=3)
    for _ in range(40):
        again.step(np.zeros(1, np.float32))
    assert np.array_equal(again.render(), later)


def test_no_render_mode_renders_nothing_and_other_modes_are_refused_naming_the_supported():
    env = uas_workbench.make("static_circle")
    env.reset(seed=0)
    assert env.render_mode is None and env.render() is None
    for mode in ["human", "ansi", "rgb"]:
        with pytest.raises(ValueError, match="rgb_array"):
            uas_workbench.make("static_circle", render_mode=mode)
    with pytest.raises(ValueError, match="None"):
        uas_workbench.make_vec("static_circle", 2, render_mode="rgb_array")


def test_gymnasium_wrappers_collect_the_frames():
    env = gym.wrappers.RenderCollection(
        gym.make("uas_workbench/StaticCircle-v0", render_mode="rgb_array")
    )
    env.reset(seed=1)
    for _ in range(5):
        env.step(env.action_space.sample())
    frames = env.render()
    assert len(frames) == 6 and all(f.shape == frames[0].shape for f in frames)
    check_env(gym.make("uas_workbench/StaticCircle-v0", render_mode="rgb_array").unwrapped)


def test_the_binding_is_made_as_stable_baselines3_make_vec_env_makes_it():
    # SB3's make_vec_env: gym.make(env_id, render_mode="rgb_array", **env_kwargs), falling
    # back to gym.make(env_id, **env_kwargs) only on a TypeError. Both must work.
    env_id = "uas_workbench/StaticCircle-v0"
    kwargs = {"render_mode": "rgb_array"}
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert env.render().ndim == 3
    assert gym.make(env_id).unwrapped.render_mode is None
