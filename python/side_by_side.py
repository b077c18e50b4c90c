#!/usr/bin/env python3
"""deepsafempc beside Gymnasium-Robotics' MaMuJoCo, from identical states.

For each task: the agents' actuator partitions; from (qpos, qvel) states that MaMuJoCo reaches
(reset with seed s, then 10·s random steps: s = 0 is a reset state, later ones have contacts), set
into both, the local (obsk=1) observations; then one control step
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
         "ant-2x4": ("Ant", "2x4"), "ant-4x2": ("Ant", "4x2"), "halfcheetah-6x1": ("HalfCheetah", "6x1"),
         "hopper-3x1": ("Hopper", "3x1"), "walker2d-2x3": ("Walker2d", "2x3"),
         "humanoid-9-8": ("Humanoid", "9|8")}


def mamujoco_env(name, conf):
    try:
        from gymnasium_robotics import mamujoco_v1
    except ImportError:
        # gymnasium-robotics 1.2.2 (the paper's stack, -v4 models): its Ant observation already
        # leaves the contact forces out.
        from gymnasium_robotics import mamujoco_v0
        return mamujoco_v0.parallel_env(name, conf, agent_obsk=1)
    # Ant-v5 adds the contact forces (cfrc_ext) to each agent's observation; -v4, which our
    # tasks and the paper's gymnasium-robotics 1.2.2 follow, leaves them out. Ask for -v4's
    # categories so that the layouts can be compared at all.
    cats = [["qpos", "qvel"], ["qpos"]] if name == "Ant" else None
    return mamujoco_v1.parallel_env(name, conf, agent_obsk=1, local_categories=cats)


def replayable_xml(u):
    """The env's model as XML that MuJoCo 3 loads: Gymnasium's file, or where it uses global
    coordinates (hopper.xml, walker2d.xml, walker2d_v5.xml), the same compiled model written in
    local ones at full precision (tools/refgen/local_mjcf.py)."""
    xml = open(u.fullpath).read()
    if 'coordinate="global"' not in xml:
        return xml
    import sys
    import tempfile

    import mujoco
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tools", "refgen"))
    from local_mjcf import rewrite
    with tempfile.TemporaryDirectory() as tmp:
        saved = os.path.join(tmp, "saved.xml")
        mujoco.mj_saveLastXML(saved, u.model)
        return rewrite(u.model, open(saved).read(), os.path.basename(u.fullpath))


def compare(task, states, rng, dump=None):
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
    row["same_partition_names"] = [sorted(p) for p in row["partitions_ours"]] == [
        sorted(p) for p in row["partitions_mamujoco"]]
    row["same_partition_sizes"] = [len(p) for p in row["partitions_ours"]] == [
        len(p) for p in row["partitions_mamujoco"]]
    obs_err, unit_err, qpos_err, qvel_err, qvel_scale = [], [], [], [], []
    generalized = [np.array([t[0] in "qv" and t[1:].isdigit() for t in tags])
                   for tags in desc["local_obs_tags"]]
    row["local_obs_compared"] = "qpos and qvel entries" if not all(g.all() for g in generalized) else "all"
    for s in range(states):
        mj.reset(seed=s)
        # State s is reached after 10·s random steps of MaMuJoCo's own (s = 0: a reset state),
        # so that later states have the feet on the floor and the contacts active.
        for _ in range(10 * s):
            mj.step(mj.map_global_action_to_local_actions(rng.uniform(-1, 1, u.model.nu)))
        qpos, qvel = u.data.qpos.copy(), u.data.qvel.copy()
        ours.reset(seed=0)
        our_obs = ours.set_state(qpos, qvel)
        mj_obs = {a: mj._get_obs_agent(i) for i, a in enumerate(mj.possible_agents)}
        if all(our_obs[a].shape == mj_obs[a].shape for a in mj.possible_agents):
            # The body quantities (the Humanoid's) are what each env's last step left, not a
            # function of the state set: the generalized coordinates are compared.
            obs_err.append(max(float(np.max(np.abs(our_obs[a] - mj_obs[a])[generalized[i]]))
                               for i, a in enumerate(mj.possible_agents)))
        if name in ("Ant", "Humanoid"):
            # MuJoCo's reset noise leaves the free joint's quaternion (qpos[3:7]) unnormalised
            # and reports it as drawn; ours holds a unit quaternion. With it normalised in both:
            qn = qpos.copy()
            qn[3:7] /= np.linalg.norm(qn[3:7])
            u.set_state(qn, qvel)
            our_obs = ours.set_state(qn, qvel)
            if all(our_obs[a].shape == mj_obs[a].shape for a in mj.possible_agents):
                unit_err.append(max(float(np.max(np.abs(our_obs[a] - mj._get_obs_agent(i))[generalized[i]]))
                                    for i, a in enumerate(mj.possible_agents)))
            u.set_state(qpos, qvel)
            ours.set_state(qpos, qvel)
        # One step with the same joint action, each env mapping it to its agents.
        joint = rng.uniform(-1, 1, u.model.nu)
        mj_acts = mj.map_global_action_to_local_actions(joint)
        mj.step(mj_acts)
        # Agent i of ours gets what MaMuJoCo gives its agent i: the partitions are compared
        # above, ours by actuator name, MaMuJoCo's by joint name (the same in HalfCheetah; the
        # Swimmer's actuators motor1_rot / motor2_rot drive joints rot2 / rot3, the Ant's
        # hip_1 … drive hip1 …).
        our_acts = {a: np.asarray(mj_acts[m], np.float64)
                    for a, m in zip(ours.possible_agents, mj.possible_agents)}
        ours.step(our_acts)
        q, v = ours.get_state()
        if dump is not None:
            dump.append({"qpos": qpos.tolist(), "qvel": qvel.tolist(), "ctrl": joint.tolist(),
                         "mamujoco_next": [u.data.qpos.tolist(), u.data.qvel.tolist()],
                         "ours_next": [q.tolist(), v.tolist()]})
        qpos_err.append(float(np.max(np.abs(q - u.data.qpos))))
        qvel_err.append(float(np.max(np.abs(v - u.data.qvel))))
        qvel_scale.append(float(np.max(np.abs(u.data.qvel))))
    row["states"] = states
    if dump is not None:
        row["xml"] = replayable_xml(u)
        row["frame_skip"] = u.frame_skip
    row["obs_max_abs_diff"] = max(obs_err) if obs_err else None
    row["obs_max_abs_diff_unit_quaternion"] = max(unit_err) if unit_err else row["obs_max_abs_diff"]
    row["step_qpos_max_abs_diff"] = max(qpos_err)
    row["step_qvel_max_abs_diff"] = max(qvel_err)
    row["step_qvel_max_abs"] = max(qvel_scale)
    return row


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--states", type=int, default=20)
    p.add_argument("--json")
    p.add_argument("--dump", help="also write the states, actions, both next states and the XML "
                   "(for python/replay_mujoco.py under another MuJoCo)")
    a = p.parse_args()
    import gymnasium_robotics
    import mujoco
    out = {"mamujoco_versions": f"gymnasium-robotics {gymnasium_robotics.__version__}, mujoco {mujoco.__version__}",
           "machine": f"{platform.machine()}, {os.cpu_count()} logical CPUs", "tasks": []}
    rng = np.random.default_rng(0)
    dumps = {}
    for task in TASKS:
        records = [] if a.dump else None
        row = compare(task, a.states, rng, records)
        if a.dump:
            dumps[task] = {"xml": row.pop("xml"), "frame_skip": row.pop("frame_skip"),
                           "records": records, "mamujoco_versions": out["mamujoco_versions"]}
        out["tasks"].append(row)
        print(json.dumps(row))
    if a.dump:
        with open(a.dump, "w") as f:
            json.dump(dumps, f)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
