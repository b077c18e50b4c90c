"""The ecosystem's own checks: PettingZoo's parallel and AEC API tests and seed test, and
Gymnasium's env checker (render check included), and PettingZoo's render test, on every task
and both observation forms."""
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test
from pettingzoo.utils.conversions import parallel_to_aec

import deepsafempc as d

# Short episodes so that the tests cross several resets (the suites step ~1,000 times).
STEPS = 150


@pytest.mark.parametrize("obs", ["safepo", "local"])
@pytest.mark.parametrize("task", d.TASKS)
def test_parallel_api(task, obs):
    parallel_api_test(d.parallel_env(task, obs=obs, max_steps=STEPS), num_cycles=1000)


@pytest.mark.parametrize("task", d.TASKS)
def test_parallel_seed(task):
    parallel_seed_test(lambda: d.parallel_env(task, max_steps=STEPS), num_cycles=500)


@pytest.mark.parametrize("obs", ["safepo", "local"])
@pytest.mark.parametrize("task", d.TASKS)
def test_aec_api(task, obs):
    api_test(parallel_to_aec(d.parallel_env(task, obs=obs, max_steps=STEPS)), num_cycles=1000)


@pytest.mark.parametrize("task", d.TASKS)
def test_gymnasium_check_env(task):
    check_env(d.joint_env(task, max_steps=STEPS), skip_render_check=True)


@pytest.mark.parametrize("task", d.TASKS)
def test_gymnasium_check_env_renders(task):
    # Gymnasium's render check: render_modes / render_fps in the metadata, an rgb_array frame.
    check_env(d.joint_env(task, max_steps=STEPS, render_mode="rgb_array"), skip_render_check=False)


@pytest.mark.parametrize("task", d.TASKS)
def test_pettingzoo_render(task):
    # render_test first builds the env with render_mode="human" only to read its metadata; ours
    # refuses "human" (there is no window), so that probe gets an env without a render mode.
    # Every mode the metadata lists ("rgb_array") is then built and checked as given.
    def make(render_mode=None):
        mode = None if render_mode == "human" else render_mode
        return parallel_to_aec(d.parallel_env(task, max_steps=STEPS, render_mode=mode))

    render_test(make)


def test_rgb_array_frames_follow_the_episode():
    env = d.parallel_env("halfcheetah-2x3", render_mode="rgb_array")
    env.reset(seed=3)
    first = env.render()
    assert first.shape == (240, 480, 3) and first.dtype == np.uint8
    assert env.metadata["render_fps"] == 20
    for _ in range(20):
        env.step({a: env.action_space(a).high for a in env.agents})
    assert (env.render() != first).any()
    assert d.parallel_env("swimmer-2x1").render() is None  # render_mode None draws nothing
    with pytest.raises(d.DeepSafeMpcError, match="render_mode"):
        d.parallel_env("ant-2x4", render_mode="human")
