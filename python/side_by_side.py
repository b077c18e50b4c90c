#!/usr/bin/env python3
"""deepsafempc beside Gymnasium-Robotics' MaMuJoCo, from identical states.

For each task: the agents' actuator partitions; from (qpos, qvel) states that MaMuJoCo's own
reset draws (seeds 0..N-1), set into both, the local (obsk=1) observations; then one control step
with the same random joint action from each of those states, and the (qpos, qvel) both reach.
Every difference is reported, not hidden: where the two models differ (-v5 vs -v4) the numbers
say by how much.

    .venv/bin/python python/side_by_side.py [--states 20] [--json docs/results/mamujoco-side-by-side.json]

Needs gymnasium-robotics (`make python-bench` installs 1.4.2).
"""
import argparse
import json
import os
import platform

import numpy as np

import deepsafempc as d

TASKS = {"halfcheetah-2x3": ("HalfCheetah", "2x3"), "swimmer-2x1": ("Swimmer", "2x1"),
         "ant-2x4": ("Ant", "2x4")}


def mamujoco_env(name, conf):
    from gymnasium_robotics import mamujoco_v1
    # Ant-v5 adds the contact forces (cfrc_ext) to each agent's observation; -v4, which our
    # tasks and the paper's gymnasium-robotics 1.2.2 follow, leaves them out. Ask for -v4's
    # categories so that the layouts can be compared at all.
    cats = [["qpos", "qvel"], ["qpos"]] if name == "Ant" else None
    return mamujoco_v1.parallel_env(name, conf, agent_obsk=1, local_categories=cats)


def compare(task, states, rng):
    name, conf = TASKS[task]
    mj = mamujoco_env(name, conf)
    u = mj.single_agent_env.unwrapped
    ours = d.parallel_env(task, obs="local")
    desc = ours._env.describe()
    row = {
        "task": task,
        "mamujoco_env": mj.single_agent_env.spec.id,
        "partitions_ours": desc["agent_actuators"],
        "partitions_mamujoco": [[n.label for n in part] for part in mj.agent_action_partitions],
        "local_obs_dims_ours": desc["obs_dims"],
        "local_obs_dims_mamujoco": [mj.observation_space(a).shape[0] for a in mj.possible_agents],
        "dt_ours": desc["dt"],
        "dt_mamujoco": float(u.dt),
    }
    row["same_partitions"] = [sorted(p) for p in row["partitions_ours"]] == [
        sorted(p) for p in row["partitions_mamujoco"]]
    obs_err, qpos_err, qvel_err, qvel_scale = [], [], [], []
    for s in range(states):
        mj.reset(seed=s)
        qpos, qvel = u.data.qpos.copy(), u.data.qvel.copy()
        ours.reset(seed=0)
        our_obs = ours.set_state(qpos, qvel)
        mj_obs = {a: mj._get_obs_agent(i) for i, a in enumerate(mj.possible_agents)}
        if all(our_obs[a].shape == mj_obs[a].shape for a in mj.possible_agents):
            obs_err.append(max(float(np.max(np.abs(our_obs[a] - mj_obs[a]))) for a in mj.possible_agents))
        # One step with the same joint action, each env mapping it to its agents.
        joint = rng.uniform(-1, 1, u.model.nu)
        mj_acts = mj.map_global_action_to_local_actions(joint)
        mj.step(mj_acts)
        names = [u.model.actuator(i).name for i in range(u.model.nu)]
        our_acts = {a: np.array([joint[names.index(n)] for n in acts])
                    for a, acts in zip(ours.possible_agents, desc["agent_actuators"])}
        ours.step(our_acts)
        q, v = ours.get_state()
        qpos_err.append(float(np.max(np.abs(q - u.data.qpos))))
        qvel_err.append(float(np.max(np.abs(v - u.data.qvel))))
        qvel_scale.append(float(np.max(np.abs(u.data.qvel))))
    row["states"] = states
    row["obs_max_abs_diff"] = max(obs_err) if obs_err else None
    row["step_qpos_max_abs_diff"] = max(qpos_err)
    row["step_qvel_max_abs_diff"] = max(qvel_err)
    row["step_qvel_max_abs"] = max(qvel_scale)
    return row


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--states", type=int, default=20)
    p.add_argument("--json")
    a = p.parse_args()
    import gymnasium_robotics
    import mujoco
    out = {"mamujoco_versions": f"gymnasium-robotics {gymnasium_robotics.__version__}, mujoco {mujoco.__version__}",
           "machine": f"{platform.machine()}, {os.cpu_count()} logical CPUs", "tasks": []}
    rng = np.random.default_rng(0)
    for task in TASKS:
        row = compare(task, a.states, rng)
        out["tasks"].append(row)
        print(json.dumps(row))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
