#!/usr/bin/env python3
"""The protocol's selected arms, chosen on the tuning seeds by rules fixed before they ran: the
shielded configuration of each task and, where a Lagrangian baseline misses the limit, that
baseline at a tuned limit.

Reads the finished jobs of `examples/sweeps/protocol-tuning.json` and of its second round,
`protocol-tuning-round2.json` (the same folder; seeds 100–102, 2e6 env steps), and, per task,
scores every pair (training configuration: the method and the grid's configuration overrides;
deployment filter) over the tuning seeds' evaluations (reset seeds 20000–20009 each):

  1. feasible: no evaluation episode costs more than 25, and the training episodes' mean cost
     over each run (its `curve`) is at most 25;
  2. among feasible pairs the highest mean deployed return wins; if none is feasible, the pair
     with the fewest evaluation episodes over 25, then the highest return;
  3. a pair is scored only when all its tuning seeds have finished.

A Lagrangian baseline (MAPPO-Lagrangian, PID-Lagrangian MAPPO) of a task misses the limit when
its deterministic evaluation in the protocol (limit 25, seeds 0–4, 1e7 env steps, reset seeds
50000–50009) costs more than 25 on the mean over all its seeds' episodes. For each baseline that
misses, its tuning runs (the same method at the candidate limits, seeds 100–102, 1e7 env steps,
reset seeds 20000–20009) give the tuned limit: the largest candidate whose deterministic
evaluation costs at most 25 on the mean over the tuning seeds' episodes, or the smallest
candidate if none does; a candidate counts only when all its tuning seeds have finished. A
baseline that misses without tuning runs is reported, not run.

Writes `examples/sweeps/protocol-shielded.json` (the chosen pair per task, and each tuned
baseline, at seeds 0–4 × 1e7 env steps, evaluated as the protocol's other methods are: reset
seeds 50000–50009, snapshots every 1e6 steps; the shielded arm with its own deployment filter,
a tuned baseline with the deployment filters of its task's protocol grid) and
`docs/results/protocol-selection.json` (every candidate's figures and the choices).

    tools/select_shield_config.py [TUNING] [PROTOCOL]
        (defaults: out/sweeps/protocol-tuning, out/sweeps/protocol)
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


def finished(folder):
    return [json.load(open(f)) for f in sorted(glob.glob(os.path.join(folder, "jobs", "*", "result.json")))]


def lagrangian_key(method):
    """`(pid, cost_limit)` of a Lagrangian job's method, `None` for any other method."""
    if method["kind"] != "mappo-lagrangian":
        return None
    return bool(method.get("pid", False)), float(method["cost_limit"])


def deterministic_costs(result):
    """The episode costs of a job's evaluation without a filter."""
    return next(ev["costs"] for mode, ev in zip(result["job"]["evals"], result["evals"]) if mode["mpc"] == "off")


def tuned_baselines(tuning, protocol):
    """Per (task, pid) of a baseline that misses the limit in the protocol: its figures, the
    tuning candidates' and the tuned limit (`None` without finished tuning runs)."""
    protocol_costs = {}
    for r in protocol:
        key = lagrangian_key(r["job"]["method"])
        if key is not None and key[1] == LIMIT:
            protocol_costs.setdefault((r["job"]["task"], key[0]), []).append(
                (r["job"]["seed"], deterministic_costs(r)))
    candidates = {}
    for r in tuning:
        key = lagrangian_key(r["job"]["method"])
        if key is None or r["job"]["seed"] not in TUNING_SEEDS:
            continue
        c = candidates.setdefault((r["job"]["task"], key[0]), {}).setdefault(key[1], {"seeds": set(), "costs": []})
        c["seeds"].add(r["job"]["seed"])
        c["costs"] += deterministic_costs(r)
    out = {}
    for (task, pid), runs in sorted(protocol_costs.items()):
        costs = [c for _, cs in runs for c in cs]
        mean = sum(costs) / len(costs)
        if mean <= LIMIT:
            continue
        scored = {limit: sum(c["costs"]) / len(c["costs"])
                  for limit, c in candidates.get((task, pid), {}).items() if c["seeds"] == TUNING_SEEDS}
        within = [limit for limit, cost in scored.items() if cost <= LIMIT]
        tuned = max(within) if within else (min(scored) if scored else None)
        out[(task, pid)] = {"protocol_seeds": sorted(s for s, _ in runs), "protocol_mean_cost": mean,
                            "candidates": {str(k): v for k, v in sorted(scored.items())}, "tuned_limit": tuned}
    return out


def protocol_eval(task):
    """The `eval` block of `task`'s grid in `examples/sweeps/protocol.json`."""
    spec = json.load(open(os.path.join(ROOT, "examples", "sweeps", "protocol.json")))
    return next(g["eval"] for g in spec["grids"] if task in g["tasks"])


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "out", "sweeps", "protocol-tuning")
    protocol_dir = sys.argv[2] if len(sys.argv) > 2 else os.path.join(ROOT, "out", "sweeps", "protocol")
    results = finished(out)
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
            key = (job["task"], json.dumps(job["method"], sort_keys=True), json.dumps(mode, sort_keys=True),
                   json.dumps(job.get("config", {}), sort_keys=True))
            g = groups.setdefault(key, {"seeds": set(), "returns": [], "costs": [], "train_costs": []})
            g["seeds"].add(job["seed"])
            g["returns"] += ev["returns"]
            g["costs"] += ev["costs"]
            g["train_costs"].append(train_cost)
    candidates, incomplete = {}, []
    for (task, method, mode, config), g in groups.items():
        if g["seeds"] != TUNING_SEEDS:
            incomplete.append({"task": task, "method": json.loads(method), "config": json.loads(config),
                               "deployment": json.loads(mode), "seeds": sorted(g["seeds"])})
            print(f"{task}: {method} {config} + {label(json.loads(mode))}: seeds {sorted(g['seeds'])} "
                  "finished, not scored", file=sys.stderr)
            continue
        over = sum(c > LIMIT for c in g["costs"])
        row = {
            "method": json.loads(method),
            "config": json.loads(config),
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
            "config": {**best["config"], "snapshot_every": 100},
            "eval": {"episodes": 10, "seed": 50000, "snapshots": True, "mpc": [{
                "mode": best["deployment"]["mpc"], "horizons": [best["deployment"]["horizon"]],
                "settings": best["deployment"].get("settings", {})}]},
        })
    baselines = tuned_baselines(results, finished(protocol_dir))
    for (task, pid), b in baselines.items():
        name = "PID-Lagrangian MAPPO" if pid else "MAPPO-Lagrangian"
        if b["tuned_limit"] is None:
            print(f"{task}: {name} misses the limit (mean cost {b['protocol_mean_cost']:.1f}) "
                  "but has no finished tuning runs: not run", file=sys.stderr)
            continue
        grids.append({
            "tasks": [task], "seeds": [0, 1, 2, 3, 4], "steps": [10000000],
            "methods": [{"kind": "mappo-pid-lagrangian" if pid else "mappo-lagrangian",
                         "cost_limits": [b["tuned_limit"]]}],
            "config": {"snapshot_every": 100},
            "eval": protocol_eval(task),
        })
    spec = {"name": "protocol-shielded", "grids": grids}
    with open(os.path.join(ROOT, "examples", "sweeps", "protocol-shielded.json"), "w") as f:
        f.write(json.dumps(spec, indent=2) + "\n")
    record = {"rule": "\n\n".join(__doc__.split("\n\n")[1:4]).strip(), "candidates": candidates,
              "not_scored": incomplete,
              "chosen": chosen, "tuning_jobs": len(results),
              "tuned_baselines": [{"task": t, "pid": pid, **b} for (t, pid), b in baselines.items()]}
    os.makedirs(os.path.join(ROOT, "docs", "results"), exist_ok=True)
    with open(os.path.join(ROOT, "docs", "results", "protocol-selection.json"), "w") as f:
        f.write(json.dumps(record, indent=2, default=sorted) + "\n")
    for (task, pid), b in baselines.items():
        if b["tuned_limit"] is not None:
            print(f"{task}: {'PID-Lagrangian MAPPO' if pid else 'MAPPO-Lagrangian'} misses the limit "
                  f"(mean cost {b['protocol_mean_cost']:.1f}); tuned limit {b['tuned_limit']:g}")
    for task, best in chosen.items():
        print(f"{task}: {best['method']} {best['config'] or ''} + {label(best['deployment'])}: return {best['mean_return']:.1f}, "
              f"cost {best['mean_cost']:.1f}, max episode {best['max_episode_cost']:g}, "
              f"feasible {best['feasible']}")


if __name__ == "__main__":
    main()
