"""The ecosystem's own checks: PettingZoo's parallel and AEC API tests and seed test, and
Gymnasium's env checker, on every task and both observation forms."""
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test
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
