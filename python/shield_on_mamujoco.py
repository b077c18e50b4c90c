#!/usr/bin/env python3
"""The DeepSafeMPC shield on other people's envs: Gymnasium-Robotics' MaMuJoCo.

A user of the paper's stack (gymnasium-robotics 1.2.2's MaMuJoCo on mujoco 2.3.3, the stack
Safety-Gymnasium's multi-agent velocity tasks are built on) takes a shipped policy folder and its
`Shield` and drives MaMuJoCo's own `parallel_env` with them: the policy acts on MaMuJoCo's global
state (`env.state()`), the shield filters the joint action from that same state, MaMuJoCo's env
steps its own MuJoCo, and the cost is Safety-Gymnasium's, computed from MaMuJoCo's `info`
(`SafeMAEnv.step`, copied verbatim into `tools/refgen/common.py`). Nothing of deepsafempc's
physics runs: the shield's model is the folder's learnt predictor.

Each task runs 10 episodes (reset seeds 50000–50009 of MaMuJoCo's own reset noise, so other
initial states than deepsafempc's evaluation of the same seeds) without the shield and with it.

    .venv-paper/bin/python python/shield_on_mamujoco.py [--episodes 10] [--json docs/results/shield-on-mamujoco.json]

`make python-shield-on-mamujoco` installs the stack and the wheel and writes the JSON the
Python chapter's table is rendered from.
"""
import argparse
import json
import os
import platform
import sys
import time

import numpy as np

import deepsafempc as d

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, os.path.join(ROOT, "tools", "refgen"))
from common import SG_COST_DEFINITION, SG_VELOCITY_THRESHOLD, sg_velocity  # noqa: E402

TASKS = {"halfcheetah-2x3": ("HalfCheetah", "2x3"), "ant-2x4": ("Ant", "2x4"),
         "swimmer-2x1": ("Swimmer", "2x1")}
COST_LIMIT = 25.0
MAX_STEPS = 1000


def mamujoco_env(scenario, conf):
    from gymnasium_robotics import mamujoco_v0
    return mamujoco_v0.parallel_env(scenario, conf, agent_obsk=1)


def joint_box(env):
    """The joint action's bounds: the agents' Box spaces, agent 0's first (deepsafempc's joint
    action is agent-major, each agent's part in MaMuJoCo 1.2.2's local order)."""
    low = np.concatenate([env.action_space(a).low for a in env.possible_agents])
    high = np.concatenate([env.action_space(a).high for a in env.possible_agents])
    return low.astype(np.float64), high.astype(np.float64)


def local_actions(env, joint):
    """The joint action split into MaMuJoCo's per-agent actions (not its global actuator order:
    on the Ant the two differ)."""
    dims = [env.action_space(a).shape[0] for a in env.possible_agents]
    parts = np.split(np.asarray(joint, np.float32), np.cumsum(dims)[:-1])
    return dict(zip(env.possible_agents, parts))


def episode(env, scenario, conf, policy, shield, seed):
    """One episode of MaMuJoCo's env from `reset(seed)`: the policy's action on MaMuJoCo's
    global state, filtered by `shield` when there is one."""
    env.reset(seed=seed)
    if shield is not None:
        shield.reset()
    ret = cost = 0.0
    interventions, solve_ms, steps, fell = 0, [], 0, False
    threshold = SG_VELOCITY_THRESHOLD[scenario][conf]
    # The policy's mean action is unbounded; MaMuJoCo's envs take actions inside their Box
    # spaces (Gymnasium's -v4 control cost is computed on the action as passed, so an action
    # outside the box would be charged for torque MuJoCo's ctrlrange never applies).
    low, high = joint_box(env)
    while steps < MAX_STEPS:
        state = env.state()
        action = np.clip(policy.act_state(state), low, high)
        if shield is not None:
            applied, info = shield.filter(state, action)
            interventions += info["intervention"] > 0.0
            solve_ms.append(info["solve_ms"])
            action = applied
        _, rew, term, trunc, infos = env.step(local_actions(env, action))
        agent0 = env.possible_agents[0]
        step_cost = float(sg_velocity(scenario, infos[agent0]) > threshold)
        if shield is not None:
            shield.record_cost(step_cost)
        ret += float(rew[agent0])
        cost += step_cost
        steps += 1
        if term[agent0]:
            fell = True
            break
        if trunc[agent0]:
            break
    row = {"seed": seed, "return": ret, "cost": cost, "steps": steps, "terminated": fell}
    if shield is not None:
        row["interventions"] = interventions
        row["solve_ms_median"] = float(np.median(solve_ms))
    return row


def run_task(task, episodes):
    scenario, conf = TASKS[task]
    folder = d.shipped(f"{task}-shielded")
    policy = d.load_policy(folder)
    env = mamujoco_env(scenario, conf)
    out = {"task": task, "mamujoco_env": env.single_agent_env.spec.id, "policy": f"{task}-shielded",
           "modes": {}}
    for mode in ("off", "shield"):
        shield = d.Shield.from_folder(folder, cost_limit=COST_LIMIT, max_steps=MAX_STEPS) \
            if mode == "shield" else None
        start = time.perf_counter()
        rows = [episode(env, scenario, conf, policy, shield, 50000 + k) for k in range(episodes)]
        costs = [r["cost"] for r in rows]
        out["modes"][mode] = {
            "episodes": rows,
            "mean_return": float(np.mean([r["return"] for r in rows])),
            "mean_cost": float(np.mean(costs)),
            "max_episode_cost": float(max(costs)),
            "episodes_over_limit": int(sum(c > COST_LIMIT for c in costs)),
            "terminated": int(sum(r["terminated"] for r in rows)),
            "wall_s": time.perf_counter() - start,
        }
        print(task, mode, {k: v for k, v in out["modes"][mode].items() if k != "episodes"}, flush=True)
    # deepsafempc's own evaluation of the same policy folder on its own env (the repository's
    # committed files; the wheel carries the policies without them).
    ours = {}
    committed = os.path.join(ROOT, "assets", "policies", f"{task}-shielded")
    for mode, name in (("off", "eval.json"), ("shield", "eval_filter.json")):
        path = os.path.join(committed, name)
        if os.path.exists(path):
            e = json.load(open(path))
            ours[mode] = {"mean_return": e["mean_return"], "mean_cost": e["mean_cost"],
                          "command": e["measured"]["command"]}
    out["deepsafempc_eval"] = ours
    return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--json")
    a = p.parse_args()
    import gymnasium_robotics
    import mujoco
    out = {
        "stack": f"gymnasium-robotics {gymnasium_robotics.__version__}, mujoco {mujoco.__version__}",
        "deepsafempc": d.__version__,
        "machine": f"{platform.machine()}, {os.cpu_count()} logical CPUs",
        "cost": SG_COST_DEFINITION,
        "cost_limit": COST_LIMIT,
        "reset_seeds": f"50000-{50000 + a.episodes - 1}",
        "tasks": [run_task(t, a.episodes) for t in TASKS],
    }
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2)
            f.write("\n")


if __name__ == "__main__":
    main()
