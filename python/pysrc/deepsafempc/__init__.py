"""deepsafempc from Python: the Safety-Gymnasium multi-agent velocity tasks (HalfCheetah 2x3,
Swimmer 2x1, Ant 2x4) on deepsafempc's Rust physics, as PettingZoo and Gymnasium environments,
a batched vector env stepped in parallel in Rust, the shipped MAPPO policies and the DeepSafeMPC
safety filter.

    import deepsafempc
    env = deepsafempc.parallel_env("halfcheetah-2x3")        # pettingzoo.ParallelEnv
    joint = deepsafempc.joint_env("ant-2x4")                   # gymnasium.Env, joint action
    venv = deepsafempc.vector_env("ant-2x4", num_envs=64)      # numpy in and out, autoreset
    policy = deepsafempc.load_policy(deepsafempc.shipped("halfcheetah-2x3-shielded"))
    shielded = deepsafempc.ShieldedParallelEnv(env, deepsafempc.Shield.from_folder(...))

Errors of the library are raised as :class:`DeepSafeMpcError` (a ``ValueError``) with its message.
"""
from __future__ import annotations

import atexit
import functools
import os
import shutil
import tempfile
from importlib import metadata as _metadata
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import gymnasium
from gymnasium import spaces
from pettingzoo import ParallelEnv

from . import _core
from ._core import DeepSafeMpcError

__all__ = [
    "__version__",
    "DeepSafeMpcError",
    "Policy",
    "TASKS",
    "parallel_env",
    "joint_env",
    "vector_env",
    "load_policy",
    "shipped",
    "shipped_policies",
    "Shield",
    "ShieldedParallelEnv",
    "DeepSafeParallelEnv",
    "DeepSafeJointEnv",
    "DeepSafeVectorEnv",
]

try:
    __version__: str = _metadata.version("deepsafempc")
except _metadata.PackageNotFoundError:  # imported from a source tree without installing
    __version__ = "0.0.0+unknown"

TASKS: List[str] = list(_core.tasks())

Obs = Dict[str, np.ndarray]
Infos = Dict[str, Dict[str, Any]]

_extracted: Dict[str, str] = {}


@functools.lru_cache(maxsize=None)
def _policies_root() -> str:
    """One temporary folder per process for the extracted policies, removed at exit."""
    root = tempfile.mkdtemp(prefix="deepsafempc-policies-")
    atexit.register(shutil.rmtree, root, True)
    return root


def shipped(name: str) -> str:
    """The folder of a policy shipped in the package, e.g. ``"halfcheetah-2x3-shielded"``.

    The policies are embedded in the native module (every wheel has them, however it was
    built); the first call writes the named one into a temporary folder, removed at exit."""
    if name not in _extracted:
        files = _core.shipped_policy_files(name)  # raises DeepSafeMpcError for an unknown name
        folder = os.path.join(_policies_root(), name)
        os.makedirs(folder, exist_ok=True)
        for file, data in files:
            with open(os.path.join(folder, file), "wb") as f:
                f.write(data)
        _extracted[name] = folder
    return _extracted[name]


def shipped_policies() -> List[str]:
    """The names :func:`shipped` knows."""
    return list(_core.shipped_policies())


def _obs_space(dim: int) -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float32)


def _as_action(x: Any, dim: int, who: str) -> List[float]:
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (dim,):
        raise DeepSafeMpcError(f"the action of {who} has shape {a.shape}; expected ({dim},)")
    return a.tolist()


class DeepSafeParallelEnv(ParallelEnv):
    """A task as a PettingZoo ``ParallelEnv``: the Safety-Gymnasium agents, float32 Box spaces,
    a shared reward, the cost and the velocities in ``infos``; ``state()`` is the global state."""

    metadata = {"name": "deepsafempc_v0", "render_modes": ["rgb_array"], "render_fps": 20,
                "is_parallelizable": True}

    def __init__(
        self,
        task: str,
        backend: str = "rapier",
        contacts: str = "mujoco",
        obs: str = "safepo",
        max_steps: int = 1000,
        render_mode: Optional[str] = None,
    ):
        if render_mode not in (None, "rgb_array"):
            raise DeepSafeMpcError(
                f"render_mode={render_mode!r}: the modes are None and 'rgb_array' "
                "(the CLI's `render` draws GIF/SVG)"
            )
        self.render_mode = render_mode
        self._env = _core.Env(task, backend, contacts, obs, max_steps)
        d = self._env.describe()
        # One frame per control step, as Gymnasium's MuJoCo envs set it (20 for dt = 0.05).
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / d["dt"])))
        self.task = d["task"]
        self.possible_agents = list(d["agents"])
        self.agents: List[str] = []
        self.max_steps = d["max_steps"]
        self.dt = d["dt"]
        self.cost_limit = d["cost_limit"]
        self._action_dims = dict(zip(self.possible_agents, d["action_dims"]))
        self.observation_spaces = {
            a: _obs_space(n) for a, n in zip(self.possible_agents, d["obs_dims"])
        }
        self.action_spaces = {
            a: spaces.Box(np.array(lo, np.float32), np.array(hi, np.float32), dtype=np.float32)
            for a, (lo, hi) in zip(self.possible_agents, d["action_bounds"])
        }
        self.state_space = _obs_space(d["state_dim"])
        self._state = np.zeros(d["state_dim"])
        self._nq, self._nv = d["nq"], d["nv"]

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    def _obs_dict(self, obs: Sequence[np.ndarray]) -> Dict[str, np.ndarray]:
        return {a: o.astype(np.float32) for a, o in zip(self.possible_agents, obs)}

    def reset(self, seed: Optional[int] = None,
              options: Optional[dict] = None) -> Tuple[Obs, Infos]:
        if seed is not None and not 0 <= int(seed) < 2**64:
            raise DeepSafeMpcError(f"seed {seed} is not in 0 .. 2**64")
        obs, state = self._env.reset(None if seed is None else int(seed))
        self._state = state
        self.agents = list(self.possible_agents)
        return self._obs_dict(obs), {a: {} for a in self.agents}

    def step(self, actions: Dict[str, Any]) -> Tuple[
            Obs, Dict[str, float], Dict[str, bool], Dict[str, bool], Infos]:
        if not self.agents:
            raise DeepSafeMpcError("the episode has ended: call reset() before stepping again")
        missing = [a for a in self.possible_agents if a not in actions]
        if missing:
            raise DeepSafeMpcError(f"no action for {missing}")
        joint = [_as_action(actions[a], self._action_dims[a], a) for a in self.possible_agents]
        obs, state, reward, cost, terminated, truncated, info = self._env.step(joint)
        self._state = state
        agents = self.agents
        if terminated or truncated:
            self.agents = []
        return (
            self._obs_dict(obs),
            {a: reward for a in agents},
            {a: terminated for a in agents},
            {a: truncated for a in agents},
            {a: dict(info) for a in agents},
        )

    def state(self) -> np.ndarray:
        """The global state (float32), what the centralised critic and the filter see."""
        return self._state.astype(np.float32)

    def global_state(self) -> np.ndarray:
        """The global state in full float64 precision."""
        return self._state.copy()

    def get_state(self) -> Tuple[np.ndarray, np.ndarray]:
        """MuJoCo's ``(qpos, qvel)``."""
        return self._env.get_state()

    def set_state(self, qpos: Any, qvel: Any) -> Obs:
        """Sets MuJoCo's ``(qpos, qvel)``; returns the observations there."""
        obs, state = self._env.set_state(
            np.asarray(qpos, np.float64).tolist(), np.asarray(qvel, np.float64).tolist()
        )
        self._state = state
        return self._obs_dict(obs)

    def render(self) -> Optional[np.ndarray]:
        """With ``render_mode="rgb_array"`` the current state as an ``(240, 480, 3)`` uint8 image
        (side view; the Swimmer from above; the camera follows the robot); otherwise None."""
        if self.render_mode == "rgb_array":
            return self._env.render_rgb(480, 240)
        return None

    def close(self):
        pass


def parallel_env(task: str, **kwargs) -> DeepSafeParallelEnv:
    """``task`` (one of ``TASKS``: ``"halfcheetah-2x3"``, ``"swimmer-2x1"``, ``"ant-2x4"``,
    ``"ant-4x2"``, ``"halfcheetah-6x1"``, ``"hopper-3x1"``, ``"walker2d-2x3"``,
    ``"humanoid-9-8"``) as a PettingZoo
    ``ParallelEnv``; ``obs="safepo"`` (global state + agent id, what DeepSafeMPC trains on) or
    ``"local"`` (MaMuJoCo's obsk=1 observation)."""
    return DeepSafeParallelEnv(task, **kwargs)


class DeepSafeJointEnv(gymnasium.Env):
    """A task as one Gymnasium env over the joint action (agent 0's actions, then agent 1's):
    the observation is the global state, ``info["cost"]`` the step's cost."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, task: str, backend: str = "rapier", contacts: str = "mujoco",
                 max_steps: int = 1000, render_mode: Optional[str] = None):
        self._par = DeepSafeParallelEnv(task, backend, contacts, "safepo", max_steps, render_mode)
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=self._par.metadata["render_fps"])
        self.task = self._par.task
        lows = [self._par.action_spaces[a].low for a in self._par.possible_agents]
        highs = [self._par.action_spaces[a].high for a in self._par.possible_agents]
        self.action_space = spaces.Box(np.concatenate(lows), np.concatenate(highs), dtype=np.float32)
        self.observation_space = self._par.state_space
        self._splits = np.cumsum([len(l) for l in lows])[:-1]

    def reset(self, *, seed: Optional[int] = None,
              options: Optional[dict] = None) -> Tuple[np.ndarray, Dict[str, Any]]:
        super().reset(seed=seed)
        if seed is None:
            # Gymnasium semantics: an unseeded reset after a seeded one continues that stream.
            seed = int(self.np_random.integers(0, 2**63))
        self._par.reset(seed=seed)
        return self._par.state(), {}

    def step(self, action: Any) -> Tuple[np.ndarray, float, bool, bool, Dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise DeepSafeMpcError(
                f"the joint action has shape {a.shape}; expected {self.action_space.shape}"
            )
        parts = np.split(a, self._splits)
        acts = dict(zip(self._par.possible_agents, parts))
        _, rewards, terms, truncs, infos = self._par.step(acts)
        a0 = self._par.possible_agents[0]
        return self._par.state(), float(rewards[a0]), bool(terms[a0]), bool(truncs[a0]), infos[a0]

    def global_state(self) -> np.ndarray:
        return self._par.global_state()

    def set_state(self, qpos: Any, qvel: Any) -> np.ndarray:
        self._par.set_state(qpos, qvel)
        return self._par.state()

    def get_state(self) -> Tuple[np.ndarray, np.ndarray]:
        return self._par.get_state()

    def render(self) -> Optional[np.ndarray]:  # type: ignore[override]
        """As :meth:`DeepSafeParallelEnv.render`."""
        return self._par.render()


def joint_env(task: str, **kwargs) -> DeepSafeJointEnv:
    """``task`` as a single-agent ``gymnasium.Env`` over the joint action."""
    return DeepSafeJointEnv(task, **kwargs)


class DeepSafeVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` copies of a task stepped in parallel in Rust with autoreset; numpy in and
    out, a ``gymnasium.vector.VectorEnv`` with Safety-Gymnasium's step (the cost beside the
    reward). ``step(actions)`` takes ``(num_envs, agents, action_dim)`` float32 and returns
    ``(obs, rewards, costs, terminations, truncations, infos)`` with ``obs`` of shape
    ``(num_envs, agents, obs_dim)``; where an episode ended, ``obs`` is the next episode's first
    observation and ``infos["final_obs"]`` the ended one's last (Gymnasium's same-step reset).
    ``single_observation_space`` and ``single_action_space`` are one env's (agents × dim).
    Agents of unequal sizes (the Humanoid's 9 and 8 actuators) take the widest: an agent's
    observation is padded with zeros, its action entries beyond its size are ignored (their
    bounds are [0, 0]); ``action_dims`` and ``obs_dims`` give each agent's own."""

    metadata = {"autoreset_mode": "SameStep", "render_modes": []}

    def __init__(self, task: str, num_envs: int, backend: str = "rapier",
                 contacts: str = "mujoco", obs: str = "safepo", max_steps: int = 1000):
        self._venv = _core.VectorEnv(task, int(num_envs), backend, contacts, obs, max_steps)
        d = self._venv.describe()
        self.task = d["task"]
        self.num_envs = int(num_envs)
        self.agents = list(d["agents"])
        self.obs_dims = list(d["obs_dims"])
        self.action_dims = list(d["action_dims"])
        self.obs_dim = max(self.obs_dims)
        self.action_dim = max(self.action_dims)
        self.state_dim = d["state_dim"]
        n_agents = len(self.agents)
        # One row of bounds per agent, zeros beyond its own size.
        low = np.zeros((n_agents, self.action_dim), np.float32)
        high = np.zeros((n_agents, self.action_dim), np.float32)
        for i, (lo, hi) in enumerate(d["action_bounds"]):
            low[i, :len(lo)] = lo
            high[i, :len(hi)] = hi
        self.action_low, self.action_high = low, high
        self.single_observation_space = spaces.Box(
            -np.inf, np.inf, shape=(n_agents, self.obs_dim), dtype=np.float32)
        self.single_action_space = spaces.Box(low, high, dtype=np.float32)
        self.observation_space = gymnasium.vector.utils.batch_space(
            self.single_observation_space, self.num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(
            self.single_action_space, self.num_envs)
        self.state: Optional[np.ndarray] = None
        self._seeds = np.random.default_rng()

    def reset(self, *, seed: Optional[int] = None,
              options: Optional[dict] = None) -> Tuple[np.ndarray, Dict[str, Any]]:
        """Resets env ``i`` with ``seed + 1000·i``; returns ``(obs, infos)``. Without a seed
        the episodes are new ones: the base seed comes from a generator that the last seeded
        reset seeded (from the OS before any), as Gymnasium's unseeded resets continue."""
        if seed is None:
            seed = int(self._seeds.integers(0, 2**63))
        elif not 0 <= int(seed) < 2**64:
            raise DeepSafeMpcError(f"seed {seed} is not in 0 .. 2**64")
        else:
            self._seeds = np.random.default_rng(int(seed))
        obs, self.state = self._venv.reset(int(seed))
        return obs, {"state": self.state}

    def step(self, actions: Any) -> Tuple[  # type: ignore[override]
            np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        a = np.asarray(actions)
        if not np.issubdtype(a.dtype, np.floating):
            raise DeepSafeMpcError(f"actions have dtype {a.dtype}; expected floating point")
        a = np.ascontiguousarray(a, dtype=np.float32)
        obs, self.state, rew, cost, term, trunc, final_obs = self._venv.step(a)
        return obs, rew, cost, term, trunc, {"state": self.state, "final_obs": final_obs}

    def close(self, **kwargs: Any) -> None:
        pass


def vector_env(task: str, num_envs: int, **kwargs) -> DeepSafeVectorEnv:
    """A batched env of ``num_envs`` copies of ``task``, stepped in parallel in Rust."""
    return DeepSafeVectorEnv(task, num_envs, **kwargs)


class Policy:
    """A trained MAPPO policy (deterministic mean actions)."""

    def __init__(self, folder: str):
        self._p = _core.load_policy_folder(os.fspath(folder))
        self.task = self._p.task

    def __call__(self, observations: Dict[str, Any]) -> Dict[str, np.ndarray]:
        """Actions (float32) from a ParallelEnv's observation dict."""
        agents = sorted(observations)
        obs = [np.asarray(observations[a], np.float64).tolist() for a in agents]
        return {a: act.astype(np.float32) for a, act in zip(agents, self._p.act(obs))}

    def act_state(self, state: Any) -> np.ndarray:
        """The joint action from the float64 global state, exactly as the Rust evaluation."""
        return self._p.act_state(np.asarray(state, np.float64).tolist())


def load_policy(folder: str) -> Policy:
    """The policy of a folder holding ``policy.safetensors`` (see :func:`shipped`)."""
    return Policy(folder)


class Shield:
    """The DeepSafeMPC safety filter of a policy folder: its predictor as the model, its
    ``mpc_settings.json``, its policy continuing the plan over the horizon, and the episode's
    cost budget (25 by default)."""

    def __init__(self, folder: str, cost_limit: float = 25.0, max_steps: int = 1000):
        self._s = _core.Shield(os.fspath(folder), float(cost_limit), int(max_steps))
        self.task = self._s.task

    @classmethod
    def from_folder(cls, folder: str, **kwargs) -> "Shield":
        return cls(folder, **kwargs)

    def reset(self) -> None:
        self._s.reset()

    @property
    def budget_left(self) -> float:
        return self._s.budget_left

    def filter(self, state: Any, proposed_action: Any) -> Tuple[np.ndarray, Dict[str, Any]]:
        """``(applied_action, info)`` for the joint ``proposed_action`` in the global ``state``."""
        return self._s.filter(
            np.asarray(state, np.float64).tolist(), np.asarray(proposed_action, np.float64).tolist()
        )

    def record_cost(self, cost: float) -> None:
        self._s.record_cost(float(cost))


class ShieldedParallelEnv(ParallelEnv):
    """Any of this package's ParallelEnvs wearing a :class:`Shield`: a step takes the policy's
    proposed actions, executes the filtered ones, and reports in each agent's info ``proposed``,
    ``applied``, ``intervention``, ``mpc_status``, ``budget_left`` (before the step), the
    predicted violation and the solve time (``solve_ms``, of which ``qp_ms`` in its QPs)."""

    def __init__(self, env: DeepSafeParallelEnv, shield: Shield):
        if env.task != shield.task:
            raise DeepSafeMpcError(f"the shield is for {shield.task}, the env is {env.task}")
        self.env = env
        self.shield = shield
        self.metadata = env.metadata
        self.possible_agents = env.possible_agents
        self.observation_spaces = env.observation_spaces
        self.action_spaces = env.action_spaces
        self.render_mode = env.render_mode

    @property
    def agents(self):
        return self.env.agents

    def observation_space(self, agent):
        return self.env.observation_space(agent)

    def action_space(self, agent):
        return self.env.action_space(agent)

    def reset(self, seed: Optional[int] = None,
              options: Optional[dict] = None) -> Tuple[Obs, Infos]:
        self.shield.reset()
        return self.env.reset(seed=seed, options=options)

    def step(self, actions: Dict[str, Any]) -> Tuple[
            Obs, Dict[str, float], Dict[str, bool], Dict[str, bool], Infos]:
        if not self.env.agents:
            raise DeepSafeMpcError("the episode has ended: call reset() before stepping again")
        proposed = np.concatenate(
            [np.asarray(actions[a], np.float64).reshape(-1) for a in self.possible_agents]
        )
        applied, finfo = self.shield.filter(self.env.global_state(), proposed)
        dims = [self.action_spaces[a].shape[0] for a in self.possible_agents]
        parts = np.split(applied, np.cumsum(dims)[:-1])
        out = self.env.step(dict(zip(self.possible_agents, parts)))
        agent0 = next(iter(out[4]))
        self.shield.record_cost(out[4][agent0]["cost"])
        for info in out[4].values():
            info.update(finfo)
            info["applied"] = applied
        return out

    def state(self):
        return self.env.state()

    def global_state(self):
        return self.env.global_state()

    def render(self) -> Optional[np.ndarray]:
        """The wrapped env's frame (the filter draws nothing of its own)."""
        return self.env.render()

    def close(self) -> None:
        self.env.close()


# Gymnasium ids for the single-agent joint envs: gymnasium.make("deepsafempc/HalfCheetah2x3-v0").
_IDS = {"halfcheetah-2x3": "HalfCheetah2x3", "swimmer-2x1": "Swimmer2x1", "ant-2x4": "Ant2x4",
        "ant-4x2": "Ant4x2", "halfcheetah-6x1": "HalfCheetah6x1", "hopper-3x1": "Hopper3x1",
        "walker2d-2x3": "Walker2d2x3", "humanoid-9-8": "Humanoid9And8"}
for _task, _name in _IDS.items():
    if _task in TASKS and f"deepsafempc/{_name}-v0" not in gymnasium.registry:
        gymnasium.register(id=f"deepsafempc/{_name}-v0",
                           entry_point="deepsafempc:DeepSafeJointEnv",
                           kwargs={"task": _task}, max_episode_steps=None)
