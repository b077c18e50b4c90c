"""Renderers of the learning chapter's tables (imported by tools/tables.py), from the shipped
policy folders and committed JSON:

    learning-results   assets/policies/<name>/{run.json,learning_curves.csv,eval.json,eval_stochastic.json}
                       (tools/ship_policy.sh) + docs/results/authors-mappo.json (external, sourced there)
    transfer           eval.json on the policy's own backend + docs/results/transfer/<name>.json
                       (tools/transfer_evals.sh: the same eval on the other backend)
"""
import csv
import os

import eval_tables
import measured

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
POLICIES = ["halfcheetah-2x3", "halfcheetah-2x3-mujoco", "halfcheetah-2x3-lag", "ant-2x4", "ant-2x4-mujoco",
            "swimmer-2x1"]
BACKEND = {"rapier": "Rapier", "mujoco": "MuJoCo"}


SHIPPED_BY = "tools/ship_policy.sh (make policies)"


def _load(*parts):
    return measured.load(os.path.join(*parts), SHIPPED_BY)


def _curve(name):
    path = os.path.join("assets", "policies", name, "learning_curves.csv")
    try:
        with open(os.path.join(ROOT, path)) as f:
            rows = [(int(r["env_steps"]), float(r["episode_return"]), float(r["episode_cost"]))
                    for r in csv.DictReader(f)]
    except (OSError, KeyError, ValueError) as e:
        raise SystemExit(f"{path}: {e!r}; it is written by {SHIPPED_BY}")
    if not rows:
        raise SystemExit(f"{path} is empty; it is written by {SHIPPED_BY}")
    return rows


def _at(curve, steps):
    """The iteration whose step count is the first at or past `steps`."""
    return next(((r, c) for s, r, c in curve if s >= steps), None)


def _num(x, reward_size):
    """Small-reward tasks (the Swimmer, returns below 200) keep a decimal."""
    return f"{x:.1f}" if abs(reward_size) < 200 else f"{x:.0f}"


def _pair(r, c, reward_size):
    return f"{_num(r, reward_size)} / {c:.0f}"


def _eval(e):
    s = e["mean_return"]
    return f"{_num(s, s)} ± {_num(e['std_return'], s)} / {e['mean_cost']:.0f} ± {e['std_cost']:.0f}"


def _algorithm(run):
    lag = run["config"]["lagrangian"]
    return "MAPPO" if lag is None else f"MAPPO-Lagrangian (limit {lag['cost_limit']:g})"


def learning_results():
    authors = measured.load("docs/results/authors-mappo.json", "hand, from the source it names (external figures)")
    rows = ["| policy | backend, algorithm | steps | training return / cost: last iteration; mean of the last 10 "
            "| training at 1e6 / 2e6 / 5e6 (those inside the run) | eval (deterministic) | eval (stochastic) "
            "| authors' MAPPO at 1e7 |",
            "|" + "---|" * 8]
    for name in POLICIES:
        folder = os.path.join("assets", "policies", name)
        run, curve = _load(folder, "run.json"), _curve(name)
        last10 = curve[-10:]
        mean10 = (sum(r for _, r, _ in last10) / len(last10), sum(c for _, _, c in last10) / len(last10))
        size = curve[-1][1]
        milestones = "; ".join(_pair(*p, size) if p else "–" for p in
                                (_at(curve, s) for s in (1_000_000, 2_000_000, 5_000_000) if s < run["total_steps"]))
        ref = authors["mappo_1e7"].get(run["task"]) if run["config"]["lagrangian"] is None else None
        rows.append(
            f"| `{name}` | {BACKEND[run['backend']]}, {_algorithm(run)} | {eval_tables.steps(run['total_steps'])} | "
            f"{_pair(*curve[-1][1:], size)}; {_pair(*mean10, size)} | {milestones} | "
            f"{_eval(_load(folder, 'eval.json'))} | {_eval(_load(folder, 'eval_stochastic.json'))} | "
            + (f"{ref['return']:g} / {ref['cost']:g} |" if ref else "– |"))
    return "\n".join(rows) + f"\n\n(Authors' figures: {authors['source']})"


def transfer():
    rows = ["| policy (trained on) | on its own backend | on the other | return kept | shortest episode there |",
            "|---|---|---|---|---|"]
    used = []
    for name in POLICIES:
        path = os.path.join("docs", "results", "transfer", f"{name}.json")
        if name.endswith("-lag"):
            continue  # the Lagrangian policy is compared on its own backend only
        run = _load("assets", "policies", name, "run.json")
        own = measured.load(path[:-len(".json")] + "-own.json", "tools/transfer_evals.sh (make mujoco-results)")
        other = measured.load(path, "tools/transfer_evals.sh (make mujoco-results)")
        used += [own, other]
        there = "MuJoCo" if run["backend"] == "rapier" else "Rapier"
        shortest = min(e["length"] for e in other["episodes"])
        rows.append(f"| `{name}` ({BACKEND[run['backend']]}) | {_eval(own)} | {there}: {_eval(other)} | "
                    f"{100 * other['mean_return'] / own['mean_return']:.1f} % | {shortest} |")
    return "\n".join(rows) + measured.rows_caption(used, "evaluations, on each policy's own backend and on the other")
