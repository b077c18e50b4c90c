#!/usr/bin/env python3
"""Throughput from Python: deepsafempc's `vector_env` and `parallel_env` against Gymnasium-
Robotics' MaMuJoCo `parallel_env` (if installed), in the same run, random actions drawn in bulk
beforehand (gymnasium's Box.sample() costs more than a physics step).

    .venv/bin/python python/bench.py --task ant-2x4 [--steps 20000] [--num-envs 64] [--json OUT]
"""
import argparse
import json
import os
import platform
import time

import numpy as np

import deepsafempc as d

MAMUJOCO = {"halfcheetah-2x3": ("HalfCheetah", "2x3"), "ant-2x4": ("Ant", "2x4"),
            "swimmer-2x1": ("Swimmer", "2x1"), "ant-4x2": ("Ant", "4x2"),
            "halfcheetah-6x1": ("HalfCheetah", "6x1"), "hopper-3x1": ("Hopper", "3x1"),
            "walker2d-2x3": ("Walker2d", "2x3"), "humanoid-9-8": ("Humanoid", "9|8")}


def _cpu_model():
    """The CPU's model name (machines differ from session to session; the ratio depends on it)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def bench_parallel(env, steps, rng):
    agents = list(env.possible_agents)
    dims = [env.action_space(a).shape[0] for a in agents]
    actions = [rng.uniform(-1, 1, (steps, n)).astype(np.float32) for n in dims]
    env.reset(seed=0)
    t = time.perf_counter()
    for i in range(steps):
        _, _, term, trunc, _ = env.step({a: actions[k][i] for k, a in enumerate(agents)})
        if not env.agents:
            env.reset()
    return steps / (time.perf_counter() - t)


def bench_mujoco_raw(env, steps, rng):
    """MuJoCo's C step alone on MaMuJoCo's own model: `mj_step` × frame_skip per control step from
    Python, no observation, reward or dict, a reset when the torso leaves the healthy height band
    (the Ant). The floor under MaMuJoCo's `parallel_env`: what its physics costs without its env."""
    import mujoco
    base = env.single_agent_env.unwrapped
    model, data, skip = base.model, base.data, base.frame_skip
    band = getattr(base, "_healthy_z_range", None)
    actions = rng.uniform(-1, 1, (steps, model.nu))
    mujoco.mj_resetData(model, data)
    t = time.perf_counter()
    for i in range(steps):
        data.ctrl[:] = actions[i]
        mujoco.mj_step(model, data, nstep=skip)
        if band is not None and not band[0] <= data.qpos[2] <= band[1]:
            mujoco.mj_resetData(model, data)
    return steps / (time.perf_counter() - t)


def bench_vector(task, num_envs, steps, rng):
    venv = d.vector_env(task, num_envs)
    venv.reset(seed=0)
    batches = max(1, steps // num_envs)
    actions = rng.uniform(-1, 1, (batches, num_envs, len(venv.agents), venv.action_dim)).astype(np.float32)
    t = time.perf_counter()
    for i in range(batches):
        venv.step(actions[i])
    return batches * num_envs / (time.perf_counter() - t)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--task", default="ant-2x4", choices=list(MAMUJOCO))
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--json")
    a = p.parse_args()
    rng = np.random.default_rng(0)
    out = {"task": a.task, "steps": a.steps, "num_envs": a.num_envs,
           "machine": f"{_cpu_model()}, {platform.machine()}, {os.cpu_count()} logical CPUs",
           "python": platform.python_version()}
    out["deepsafempc_vector_env"] = bench_vector(a.task, a.num_envs, a.steps, rng)
    out["deepsafempc_parallel_env"] = bench_parallel(d.parallel_env(a.task), a.steps, rng)
    try:
        from gymnasium_robotics import mamujoco_v1
        import gymnasium_robotics, mujoco
        name, conf = MAMUJOCO[a.task]
        env = mamujoco_v1.parallel_env(name, conf)
        out["mamujoco_parallel_env"] = bench_parallel(env, a.steps, rng)
        out["mujoco_raw_step"] = bench_mujoco_raw(env, a.steps, rng)
        out["mamujoco_versions"] = f"gymnasium-robotics {gymnasium_robotics.__version__}, mujoco {mujoco.__version__}"
        out["vector_speedup"] = out["deepsafempc_vector_env"] / out["mamujoco_parallel_env"]
        out["parallel_speedup"] = out["deepsafempc_parallel_env"] / out["mamujoco_parallel_env"]
        # What the targets ask of a physics step, in units of MuJoCo's own C step on this CPU:
        # 10× MaMuJoCo from the vector env over every core, 3× from one parallel_env.
        cores = os.cpu_count() or 1
        out["vector_10x_in_mujoco_steps_per_core"] = (
            10 * out["mamujoco_parallel_env"] / (cores * out["mujoco_raw_step"]))
        out["parallel_3x_in_mujoco_steps"] = 3 * out["mamujoco_parallel_env"] / out["mujoco_raw_step"]
    except (ImportError, AttributeError) as e:
        out["mamujoco_parallel_env"] = None
        out["mamujoco_missing"] = str(e)
    for k, v in out.items():
        print(f"{k:>26}: {v:,.0f}" if isinstance(v, float) and v > 100 else f"{k:>26}: {v}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
