"""Our own checks of the bindings: seeding across instances and processes, the vector env
against single envs, set_state, the shield against the Rust evaluation, and bad input."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import deepsafempc as d

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")


def rollout_digest(task, seed, steps=200):
    """A digest of a seeded rollout under fixed pseudo-random actions."""
    env = d.parallel_env(task)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    total = []
    for _ in range(steps):
        acts = {a: rng.uniform(-1, 1, env.action_space(a).shape) for a in env.agents}
        obs, rew, term, trunc, info = env.step(acts)
        total.append(float(next(iter(rew.values()))))
        if not env.agents:
            break
    return repr((total, env.global_state().tolist()))


@pytest.mark.parametrize("task", d.TASKS)
def test_seeding_is_reproducible_across_instances_and_processes(task):
    here = rollout_digest(task, 7)
    assert rollout_digest(task, 7) == here
    assert rollout_digest(task, 8) != here
    code = (
        "import sys; sys.path.insert(0, %r); from test_bindings import rollout_digest; "
        "print(rollout_digest(%r, 7))" % (os.path.dirname(os.path.abspath(__file__)), task)
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == here


@pytest.mark.parametrize("task", d.TASKS)
def test_vector_env_equals_single_envs_and_autoresets(task):
    n, steps = 3, 120
    venv = d.vector_env(task, n, max_steps=50)
    obs, info = venv.reset(seed=100)
    singles = [d.parallel_env(task, max_steps=50) for _ in range(n)]
    first = [s.reset(seed=100 + 1000 * i)[0] for i, s in enumerate(singles)]

    def padded(obs_by_agent, agents):
        # Agents of unequal sizes (the Humanoid's) share the widest: zeros after their own.
        rows = np.zeros((len(agents), venv.obs_dim), np.float32)
        for k, a in enumerate(agents):
            rows[k, :len(obs_by_agent[a])] = obs_by_agent[a]
        return rows

    for i in range(n):
        np.testing.assert_array_equal(obs[i], padded(first[i], singles[i].possible_agents))
    assert venv.single_action_space.shape == (len(venv.agents), venv.action_dim)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(steps):
        acts = rng.uniform(-1, 1, (n, len(venv.agents), venv.action_dim)).astype(np.float32)
        obs, rew, cost, term, trunc, info = venv.step(acts)
        for i, s in enumerate(singles):
            o, r, te, tr, inf = s.step({a: acts[i, k, :venv.action_dims[k]]
                                        for k, a in enumerate(s.possible_agents)})
            a0 = s.possible_agents[0]
            assert rew[i] == r[a0] and cost[i] == inf[a0]["cost"]
            assert term[i] == te[a0] and trunc[i] == tr[a0]
            np.testing.assert_array_equal(info["final_obs"][i], padded(o, s.possible_agents))
            if te[a0] or tr[a0]:
                ends += 1
                s.reset(seed=None)
    assert ends >= n * 2, "episodes of 50 steps end twice in 120 steps"


def test_set_state_round_trips_and_sets_the_observation():
    env = d.parallel_env("halfcheetah-2x3")
    env.reset(seed=3)
    qpos, qvel = env.get_state()
    qpos = qpos + 0.01
    obs = env.set_state(qpos, qvel)
    q2, v2 = env.get_state()
    np.testing.assert_allclose(q2, qpos)
    np.testing.assert_allclose(v2, qvel)
    assert set(obs) == set(env.possible_agents)


def test_the_shield_gives_the_rust_evaluations_numbers():
    """Episode 0 of the shipped HalfCheetah shielded policy's committed evaluation (`eval --mpc
    filter --seed 50000`), replayed from Python: same return and cost."""
    folder = d.shipped("halfcheetah-2x3-shielded")
    with open(os.path.join(ROOT, "assets/policies/halfcheetah-2x3-shielded/eval_filter.json")) as f:
        want = json.load(f)["episodes"][0]
    policy = d.load_policy(folder)
    env = d.ShieldedParallelEnv(d.parallel_env("halfcheetah-2x3"), d.Shield.from_folder(folder))
    env.reset(seed=50000)
    ret = cost = 0.0
    unshielded_cost = 0
    while env.agents:
        proposed = policy.act_state(env.global_state())
        acts = {"agent_0": proposed[:3], "agent_1": proposed[3:]}
        _, rew, _, _, info = env.step(acts)
        i0 = info["agent_0"]
        assert i0["budget_left"] <= 25.0 and i0["intervention"] >= 0.0
        assert 0.0 <= i0["qp_ms"] <= i0["solve_ms"]
        ret += rew["agent_0"]
        cost += i0["cost"]
    assert cost == want["cost"], (cost, want)
    assert ret == pytest.approx(want["return"], rel=1e-9), (ret, want)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: d.parallel_env("walker-2x3"), "unknown task"),
        (lambda: d.parallel_env("ant-2x4", obs="pixels"), "unknown obs"),
        (lambda: d.parallel_env("ant-2x4", backend="bullet"), "unknown backend"),
        (lambda: d.parallel_env("ant-2x4", max_steps=0), "max_episode_steps"),
        (lambda: d.vector_env("ant-2x4", 0), "num_envs"),
        (lambda: d.load_policy("/nonexistent/policy"), "nonexistent"),
    ],
)
def test_bad_input_raises_a_named_error(call, message):
    with pytest.raises(d.DeepSafeMpcError, match=message):
        call()


def test_bad_actions_raise_instead_of_crashing():
    env = d.parallel_env("ant-2x4")
    env.reset(seed=0)
    with pytest.raises(d.DeepSafeMpcError, match="shape"):
        env.step({a: np.zeros(3) for a in env.possible_agents})
    with pytest.raises(d.DeepSafeMpcError, match="non-finite"):
        env.step({a: np.full(4, np.nan) for a in env.possible_agents})
    with pytest.raises(d.DeepSafeMpcError, match="no action"):
        env.step({})
    venv = d.vector_env("ant-2x4", 2)
    venv.reset(seed=0)
    with pytest.raises(d.DeepSafeMpcError, match="shape"):
        venv.step(np.zeros((2, 2, 3), np.float32))
    with pytest.raises(d.DeepSafeMpcError, match="dtype"):
        venv.step(np.zeros((2, 2, 4), np.int64))
    bad = np.zeros((2, 2, 4), np.float32)
    bad[1, 0, 2] = np.inf
    with pytest.raises(d.DeepSafeMpcError, match=r"actions\[1, 0, 2\]"):
        venv.step(bad)
    with pytest.raises(d.DeepSafeMpcError, match="finite"):
        env.set_state([np.nan] * 15, [0.0] * 14)
    shield = d.Shield.from_folder(d.shipped("ant-2x4-shielded"))
    with pytest.raises(d.DeepSafeMpcError, match="state has"):
        shield.filter([0.0] * 3, [0.0] * 8)


def test_the_shipped_policies_come_with_any_build():
    """Embedded in the native module: `pip install ./python` has them as `make python` does."""
    assert d.shipped_policies() == ["halfcheetah-2x3-shielded", "ant-2x4-shielded", "swimmer-2x1-shielded"]
    for name in d.shipped_policies():
        folder = d.shipped(name)
        assert sorted(os.listdir(folder)) == ["mpc_settings.json", "policy.safetensors", "predictor.safetensors"]
        with open(os.path.join(ROOT, "assets/policies", name, "policy.safetensors"), "rb") as f:
            assert open(os.path.join(folder, "policy.safetensors"), "rb").read() == f.read()
    with pytest.raises(d.DeepSafeMpcError, match="no shipped policy"):
        d.shipped("walker-2x3-shielded")


def test_a_damaged_policy_folder_raises(tmp_path):
    src = d.shipped("swimmer-2x1-shielded")
    for name in os.listdir(src):
        data = open(os.path.join(src, name), "rb").read()
        if name == "policy.safetensors":
            data = data[: len(data) // 2]
        open(tmp_path / name, "wb").write(data)
    with pytest.raises(d.DeepSafeMpcError):
        d.load_policy(str(tmp_path))
    with pytest.raises(d.DeepSafeMpcError):
        d.Shield.from_folder(str(tmp_path))


def test_the_package_is_typed_versioned_and_registered():
    import gymnasium
    import importlib.resources

    assert d.__version__ and d.__version__ != "0.0.0+unknown"
    files = importlib.resources.files("deepsafempc")
    assert (files / "py.typed").is_file() and (files / "_core.pyi").is_file()
    env = gymnasium.make("deepsafempc/HalfCheetah2x3-v0")
    obs, _ = env.reset(seed=3)
    assert obs.shape == env.observation_space.shape
    assert isinstance(d.load_policy(d.shipped("ant-2x4-shielded")), d.Policy)


def test_the_vector_env_is_a_gymnasium_vector_env_whose_unseeded_resets_are_new_episodes():
    import gymnasium

    venv = d.vector_env("swimmer-2x1", 3, max_steps=20)
    assert isinstance(venv, gymnasium.vector.VectorEnv)
    assert venv.single_observation_space.shape == (2, venv.obs_dim)
    assert venv.single_action_space.shape == (2, venv.action_dim)
    assert venv.observation_space.shape == (3, 2, venv.obs_dim)
    assert venv.action_space.shape == (3, 2, venv.action_dim)
    seeded = [venv.reset(seed=5)[0] for _ in range(2)]
    assert np.array_equal(seeded[0], seeded[1]), "a seed fixes the episodes"
    after_seed = venv.reset()[0]
    assert not np.array_equal(after_seed, seeded[0]), "an unseeded reset is a new episode"
    venv.reset(seed=5)
    assert np.array_equal(venv.reset()[0], after_seed), "and continues the seeded stream"
    obs, rew, cost, term, trunc, info = venv.step(venv.action_space.sample())
    assert obs.shape == venv.observation_space.shape and rew.shape == (3,)


def test_the_shielded_env_renders_the_wrapped_env():
    env = d.parallel_env("halfcheetah-2x3", render_mode="rgb_array")
    shielded = d.ShieldedParallelEnv(env, d.Shield.from_folder(d.shipped("halfcheetah-2x3-shielded")))
    shielded.reset(seed=1)
    frame = shielded.render()
    assert frame is not None and frame.shape == (240, 480, 3)


def test_the_stubs_match_the_native_module_and_the_package_type_checks():
    # mypy's stubtest compares _core.pyi with the module pyo3 built; mypy then checks the
    # package's own annotations against it (installed by `make python`).
    import tempfile

    with tempfile.TemporaryDirectory() as scratch:  # not the source tree: the installed package
        for args in (["-m", "mypy.stubtest", "deepsafempc._core"],
                     ["-m", "mypy", "--ignore-missing-imports", "-p", "deepsafempc"]):
            out = subprocess.run([sys.executable, *args], capture_output=True, text=True,
                                 cwd=scratch)
            assert out.returncode == 0, out.stdout + out.stderr
