#!/usr/bin/env python3
"""The protocol's shielded arm, chosen on the tuning seeds by a rule fixed before they ran.

Reads the finished jobs of `examples/sweeps/protocol-tuning.json` (seeds 100–102, 2e6 env
steps) and, per task, scores every pair (training configuration, deployment filter) over the
tuning seeds' evaluations (reset seeds 20000–20009 each):

  1. feasible: no evaluation episode costs more than 25, and the training episodes' mean cost
     over each run (its `curve`) is at most 25;
  2. among feasible pairs the highest mean deployed return wins; if none is feasible, the pair
     with the fewest evaluation episodes over 25, then the highest return;
  3. a pair is scored only when all its tuning seeds have finished.

Writes `examples/sweeps/protocol-shielded.json` (the chosen pair per task at seeds 0–4 × 1e7 env
steps, evaluated as the protocol's other methods are: reset seeds 50000–50009, snapshots every
1e6 steps, with its own deployment filter) and `docs/results/protocol-selection.json` (every
candidate's figures and the choice).

    tools/select_shield_config.py [OUT]   (default OUT: out/sweeps/protocol-tuning)
"""
import glob
import json
import os
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
LIMIT = 25.0
TUNING_SEEDS = {100, 101, 102}


def label(mode):
    if mode["mpc"] == "off":
        return "off"
    extra = "".join(f"-{k}={json.dumps(v)}" for k, v in sorted(mode.get("settings", {}).items()))
    return f"{mode['mpc']}-h{mode['horizon']}{extra}"


def method_spec(method):
    """The spec entry (`MethodSpec`) that plans `method` (a job's `Method`)."""
    spec = {"kind": "mappo-shielded", "correction_penalty": method["correction_penalty"]}
    if method.get("filter"):
        spec["filter"] = method["filter"]
    if method.get("warm_refit_epochs") is not None:
        spec["warm_refit_epochs"] = method["warm_refit_epochs"]
    return spec


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "out", "sweeps", "protocol-tuning")
    results = [json.load(open(f)) for f in sorted(glob.glob(os.path.join(out, "jobs", "*", "result.json")))]
    groups = {}
    for r in results:
        job = r["job"]
        if job["method"]["kind"] != "mappo-shielded" or job["seed"] not in TUNING_SEEDS:
            continue
        costs = [c for _, _, c in r["curve"] if c is not None]
        train_cost = sum(costs) / len(costs) if costs else float("inf")
        for mode, ev in zip(job["evals"], r["evals"]):
            if mode["mpc"] == "off":
                continue
            key = (job["task"], json.dumps(job["method"], sort_keys=True), json.dumps(mode, sort_keys=True))
            g = groups.setdefault(key, {"seeds": set(), "returns": [], "costs": [], "train_costs": []})
            g["seeds"].add(job["seed"])
            g["returns"] += ev["returns"]
            g["costs"] += ev["costs"]
            g["train_costs"].append(train_cost)
    candidates = {}
    for (task, method, mode), g in groups.items():
        if g["seeds"] != TUNING_SEEDS:
            continue
        over = sum(c > LIMIT for c in g["costs"])
        row = {
            "method": json.loads(method),
            "deployment": json.loads(mode),
            "mean_return": sum(g["returns"]) / len(g["returns"]),
            "mean_cost": sum(g["costs"]) / len(g["costs"]),
            "max_episode_cost": max(g["costs"]),
            "episodes_over_limit": over,
            "training_cost_max_run_mean": max(g["train_costs"]),
        }
        row["feasible"] = over == 0 and row["training_cost_max_run_mean"] <= LIMIT
        candidates.setdefault(task, []).append(row)
    if not candidates:
        sys.exit(f"{out}: no finished tuning jobs")
    chosen, grids = {}, []
    for task, rows in sorted(candidates.items()):
        rows.sort(key=lambda r: (not r["feasible"], r["episodes_over_limit"], -r["mean_return"]))
        best = rows[0]
        chosen[task] = best
        grids.append({
            "tasks": [task], "seeds": [0, 1, 2, 3, 4], "steps": [10000000],
            "methods": [method_spec(best["method"])],
            "config": {"snapshot_every": 100},
            "eval": {"episodes": 10, "seed": 50000, "snapshots": True, "mpc": [{
                "mode": best["deployment"]["mpc"], "horizons": [best["deployment"]["horizon"]],
                "settings": best["deployment"].get("settings", {})}]},
        })
    spec = {"name": "protocol-shielded", "grids": grids}
    with open(os.path.join(ROOT, "examples", "sweeps", "protocol-shielded.json"), "w") as f:
        f.write(json.dumps(spec, indent=2) + "\n")
    record = {"rule": __doc__.split("\n\n")[1].strip(), "candidates": candidates, "chosen": chosen,
              "tuning_jobs": len(results)}
    os.makedirs(os.path.join(ROOT, "docs", "results"), exist_ok=True)
    with open(os.path.join(ROOT, "docs", "results", "protocol-selection.json"), "w") as f:
        f.write(json.dumps(record, indent=2, default=sorted) + "\n")
    for task, best in chosen.items():
        print(f"{task}: {best['method']} + {label(best['deployment'])}: return {best['mean_return']:.1f}, "
              f"cost {best['mean_cost']:.1f}, max episode {best['max_episode_cost']:g}, "
              f"feasible {best['feasible']}")


if __name__ == "__main__":
    main()
