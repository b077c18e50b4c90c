#!/usr/bin/env python3
"""Task dimensions, MaMuJoCo partitions, observation maps and observation samples of the eight
Safety-Gymnasium multi-agent velocity tasks, from the paper's stack itself.

Safety-Gymnasium 1.0.0 does not install on this machine's Python 3.11 (its pinned pygame does not
build, and its dataclasses fail under 3.11), so its `SafeMAEnv` is reproduced here: it is
Gymnasium-Robotics 1.2.2's `MultiAgentMujocoEnv` plus a cost from `info`, whose formula
(`common.sg_velocity`) and thresholds are copied verbatim from `safe_mujoco_multi.py`.

Run with the paper stack's venv (mujoco 2.3.3, gymnasium 0.28.1, gymnasium-robotics 1.2.2):
    .venv-paper/bin/python tools/refgen/sg_info.py
Writes out/refdata/safety_gymnasium_v4/tasks.json (the original file's format, all eight tasks)
and <task>_obs.json: a 40-step MaMuJoCo rollout with every agent's observation and the state at
full precision, and the observation index map probed from MaMuJoCo's own observation function.
"""

from __future__ import annotations

import hashlib
import os

import mujoco
import numpy as np
from gymnasium_robotics.envs.multiagent_mujoco.mujoco_multi import MultiAgentMujocoEnv

from common import (
    SG_COST_DEFINITION,
    SG_VELOCITY_THRESHOLD,
    TASKS,
    full,
    log,
    out_root,
    r6,
    versions,
    write_json,
)

OBJ = mujoco.mjtObj
ROLLOUT_STEPS = 40
REWARD_KEYS = [
    "_forward_reward_weight", "_ctrl_cost_weight", "_contact_cost_weight", "_healthy_reward",
    "_terminate_when_unhealthy", "_healthy_z_range", "_healthy_state_range", "_healthy_angle_range",
    "_contact_force_range", "_main_body", "_reset_noise_scale", "_exclude_current_positions_from_observation",
    "_include_cfrc_ext_in_observation", "_use_contact_forces",
]


def reward_params(u) -> dict:
    return {k.lstrip("_"): getattr(u, k) for k in REWARD_KEYS if hasattr(u, k)}


# The body quantities MaMuJoCo's Humanoid observation reads from mjData, and the offsets their
# probe values start at (apart from each other and from qpos's and qvel's).
BODY_ARRAYS = {"cinert": 10.0, "cvel": 20.0, "cfrc_ext": 30.0, "qfrc_actuator": 40.0}


def probe_index_map(env, agent_id):
    """Each observation entry as 'q<i>' / 'v<j>', or for the body quantities the Humanoid observes
    '<array><body>.<k>' ('cinert3.7': cinert[3][7]) and 'a<j>' (qfrc_actuator[j]), None for
    entries that are none of these; and whether a large qvel comes back clipped (Hopper, Walker2d).
    Every array is set to distinct values and the observation function called, without a step."""
    d = env.single_agent_env.unwrapped.data
    nq, nv = d.qpos.size, d.qvel.size
    saved = {name: getattr(d, name).copy() for name in ["qpos", "qvel", *BODY_ARRAYS]}
    d.qpos[:] = 0.001 * (np.arange(nq) + 1)
    d.qvel[:] = -0.001 * (np.arange(nv) + 1)
    for name, base in BODY_ARRAYS.items():
        a = getattr(d, name)
        a[...] = (base + 0.001 * np.arange(a.size)).reshape(a.shape)
    obs = env._get_obs_agent(agent_id)
    tags = []
    for x in obs:
        i = np.flatnonzero(np.isclose(d.qpos, x, rtol=0, atol=1e-12))
        j = np.flatnonzero(np.isclose(d.qvel, x, rtol=0, atol=1e-12))
        tag = f"q{i[0]}" if len(i) == 1 else f"v{j[0]}" if len(j) == 1 else None
        for name in BODY_ARRAYS:
            a = getattr(d, name)
            hit = np.flatnonzero(np.isclose(a.reshape(-1), x, rtol=0, atol=1e-9))
            if tag is None and len(hit) == 1:
                tag = f"a{hit[0]}" if a.ndim == 1 else f"{name}{hit[0] // a.shape[1]}.{hit[0] % a.shape[1]}"
        tags.append(tag)
    d.qvel[:] = 50.0
    big = env._get_obs_agent(agent_id)
    clipped = sorted({float(big[k]) for k, t in enumerate(tags) if t and t[0] == "v"})
    for name, value in saved.items():
        getattr(d, name)[...] = value
    return tags, clipped


def task_info(scenario, conf, env):
    se, u = env.single_agent_env, env.single_agent_env.unwrapped
    m = u.model
    agents = list(env.possible_agents)
    partitions = {}
    for aid, part in enumerate(env.agent_action_partitions):
        partitions[agents[aid]] = [
            {
                "node": node.label,
                "global_action_index": int(node.act_ids),
                "actuator_joint": mujoco.mj_id2name(m, OBJ.mjOBJ_JOINT, int(m.actuator_trnid[int(node.act_ids)][0])),
                "qpos_ids": r6(np.atleast_1d(node.qpos_ids).tolist()),
                "qvel_ids": r6(np.atleast_1d(node.qvel_ids).tolist()),
            }
            for node in part
        ]
    src = u.fullpath
    return {
        "scenario": scenario,
        "agent_conf": conf,
        "agent_obsk": env.agent_obsk,
        "single_agent_env_id": se.spec.id,
        "max_episode_steps": se.spec.max_episode_steps,
        "timestep": m.opt.timestep,
        "frame_skip": u.frame_skip,
        "dt": u.dt,
        "nq": m.nq,
        "nv": m.nv,
        "nu": m.nu,
        "single_agent_obs_size": int(se.observation_space.shape[0]),
        "global_state_size": int(np.asarray(env.state()).shape[0]),
        "agents": agents,
        "obs_size_per_agent": {a: int(env.observation_space(a).shape[0]) for a in agents},
        "action_size_per_agent": {a: int(env.action_space(a).shape[0]) for a in agents},
        "action_low_high": [se.action_space.low, se.action_space.high],
        "partition": partitions,
        "local_categories": env.k_categories,
        "global_categories": list(env.global_categories),
        "mujoco_globals": [n.label for n in env.mujoco_globals],
        "k_dicts": {
            agents[aid]: {str(k): [n.label for n in v] for k, v in kd.items()} for aid, kd in enumerate(env.k_dicts)
        },
        "init_qpos": u.init_qpos,
        "init_qvel": u.init_qvel,
        "reward_params": reward_params(u),
        "sg_velocity_threshold": SG_VELOCITY_THRESHOLD[scenario][conf],
        "sg_cost_definition": SG_COST_DEFINITION,
        "xml_source_file": os.path.basename(src),
        "xml_source_sha256": hashlib.sha256(open(src, "rb").read()).hexdigest(),
    }


def rollout(scenario, conf, stem):
    """40 steps of MaMuJoCo from reset(seed=0) with the task's own reset noise."""
    from common import sg_velocity

    env = MultiAgentMujocoEnv(scenario, conf, agent_obsk=1)
    obs, _ = env.reset(seed=0)
    u = env.single_agent_env.unwrapped
    d = u.data
    nu = u.model.nu
    actions = np.random.RandomState(1).uniform(-1.0, 1.0, size=(ROLLOUT_STEPS, nu)).round(6)
    agents = list(env.possible_agents)
    index_maps, clips = {}, {}
    for aid, a in enumerate(agents):
        index_maps[a], clips[a] = probe_index_map(env, aid)
    rows = {"qpos": [], "qvel": [], "state": [], "reward": [], "cost": [], "terminated": [], "x_velocity": []}
    rows["obs"] = {a: [] for a in agents}
    init = {"qpos": full(d.qpos), "qvel": full(d.qvel), "state": full(env.state()), "obs": {a: full(obs[a]) for a in agents}}
    for k in range(ROLLOUT_STEPS):
        split = env.map_global_action_to_local_actions(actions[k])
        obs, rew, term, trunc, info = env.step(split)
        info0 = info[agents[0]]
        rows["qpos"].append(full(d.qpos))
        rows["qvel"].append(full(d.qvel))
        rows["state"].append(full(env.state()))
        rows["reward"].append(full(rew[agents[0]]))
        rows["cost"].append(float(sg_velocity(scenario, info0) > SG_VELOCITY_THRESHOLD[scenario][conf]))
        rows["terminated"].append(bool(term[agents[0]]))
        rows["x_velocity"].append(full(info0["x_velocity"]))
        for a in agents:
            rows["obs"][a].append(full(obs[a]))
        if term[agents[0]]:
            break
    header = {
        "task": scenario,
        "partition": conf,
        "stack": "gymnasium-robotics 1.2.2 MultiAgentMujocoEnv(agent_obsk=1) on the -v4 env, the cost of "
        "safety-gymnasium 1.0.0's SafeMAEnv (see tools/refgen/sg_info.py)",
        "reset": "env.reset(seed=0) with the task's default reset noise",
        "actions": "np.random.RandomState(1).uniform(-1, 1, size=(40, nu)), rounded to 6 decimals; row k is the "
        "global action of step k (MaMuJoCo's map_global_action_to_local_actions splits it)",
        "obs_index_map": index_maps,
        "obs_index_map_note": "each entry of an agent's observation as qpos[i] ('q<i>'), qvel[j] ('v<j>'), a body "
        "quantity ('cinert<b>.<k>', 'cvel<b>.<k>', 'cfrc_ext<b>.<k>': row b, entry k of that mjData array) or "
        "qfrc_actuator[j] ('a<j>'), probed by MaMuJoCo's own observation function on distinct values set into each "
        "array; null where an entry is none of these",
        "qvel_clip_probe": clips,
        "qvel_clip_probe_note": "the values the qvel entries take when every qvel is set to 50 (a clip shows as 10)",
        "rows_note": "row k is after step k; the run stops at the first termination",
        "versions": versions(),
    }
    return {"header": header, "init": init, "actions": actions.tolist(), "steps": rows}


def main():
    od = os.path.join(out_root(), "safety_gymnasium_v4")
    out = {
        "description": "Task dimensions, MaMuJoCo partitions and compiled MuJoCo parameters, "
        "as reported by the installed packages (see 'versions').",
        "versions": versions(),
        "tasks": {},
    }
    for scenario, conf, stem, _robot in TASKS:
        env = MultiAgentMujocoEnv(scenario, conf, agent_obsk=1, reset_noise_scale=0.0)
        env.reset(seed=0)
        out["tasks"][stem] = r6(task_info(scenario, conf, env))
        write_json(os.path.join(od, f"{stem}_obs.json"), rollout(scenario, conf, stem))
        log(scenario, conf, "obs/agent", out["tasks"][stem]["obs_size_per_agent"], "state",
            out["tasks"][stem]["global_state_size"])
    write_json(os.path.join(od, "tasks.json"), out, compact_keys=())


if __name__ == "__main__":
    main()
