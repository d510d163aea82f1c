"""Rendering of the env: frames, the human window on a headless machine, the missing extra."""

import sys

import numpy as np
import pytest

import usv_formation_env as usv
from baselines import NSBPolicy


def test_rgb_frames_have_the_configured_size_and_change():
    env = usv.parallel_env(render_mode="rgb_array", config={"env": {"render_width": 400, "render_height": 300}})
    obs, _ = env.reset(seed=0)
    first = env.render()
    assert first.shape == (300, 400, 3) and first.dtype == np.uint8
    policy = NSBPolicy(env)
    for _ in range(20):
        obs, *_ = env.step(policy(obs))
    second = env.render()
    assert second.shape == first.shape and not np.array_equal(first, second)
    env.close()


@pytest.mark.parametrize("mode", ["residual", "thrust"])
def test_rgb_frames_in_every_action_mode(mode):
    env = usv.parallel_env(
        action_mode=mode, render_mode="rgb_array", obstacles=[{"type": "polygon", "vertices": [(60, -10), (60, 10), (80, 0)]}]
    )
    env.reset(seed=0)
    assert env.render().ndim == 3


def test_human_mode_without_a_display_warns_and_returns_none():
    with pytest.warns(UserWarning, match="interactive matplotlib backend"):
        env = usv.parallel_env(render_mode="human", max_time=0.2)
        env.reset(seed=0)
    assert env.render() is None
    env.step({a: np.zeros(2, np.float32) for a in env.agents})
    env.close()


def test_missing_matplotlib_names_the_plot_extra(monkeypatch):
    env = usv.parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(ImportError, match=r"usv-formation\[plot\]"):
        env.render()
