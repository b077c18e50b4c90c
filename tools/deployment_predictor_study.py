#!/usr/bin/env python3
"""Which predictor a policy trained through the shield should be deployed with: the run's own
online predictor (what the protocol's shielded jobs evaluate with, fitted on the training
buffer while the policy was still learning), or one fitted afterwards by the data loop on the
trained policy itself (`predictor fit`: perturbed episodes, then filter-on rounds, as the
protocol fits the baselines' predictors, with the job's own predictor plan).

For every finished shielded job of a sweep, both predictors are evaluated by the current build
with each of the job's deployment filters on the job's own evaluation episodes (its reset seeds,
no time budget): the online one again, so that the two are compared by one build. Writes
docs/results/deployment-predictor/<sweep>/<job>.json (the figures and each evaluation's own
record); the fitted predictors go to out/deployment-predictor/.

The rule that reads the tuning sweep's results was written after a look at the shipped
shielded policies on the tuning reset seeds (where the data loop's predictor kept the Swimmer's
return at half the online one's cost) and before any tuning run's data-loop figures
(`choose` below): per task and deployment filter, a predictor is feasible when none of the
tuning seeds' evaluation episodes costs more than 25; the feasible one with the higher mean
return wins, else the one with fewer episodes over 25, then the higher return; ties keep the
online predictor (what the protocol already runs); a group is scored only when all three tuning
seeds have finished.

    tools/deployment_predictor_study.py run SWEEP_DIR [--bin BIN] [--task TASK]
    tools/deployment_predictor_study.py choose docs/results/deployment-predictor/protocol-tuning
        (also writes docs/results/deployment-predictor/protocol-tuning-choice.json)
"""
import argparse
import glob
import json
import os
import shutil
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from select_shield_config import label  # noqa: E402  (the sweep's evaluation label)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LIMIT = 25.0
TUNING_SEEDS = 3  # seeds 100–102: a group is scored only when all of them have finished


def evaluate(bin_, task, policy, predictor, mode, job):
    """`eval --mpc filter` of `policy` with `predictor` and the deployment filter `mode`."""
    settings = os.path.join(policy, "eval_settings.json")
    with open(settings, "w") as f:
        json.dump(mode.get("settings", {}), f)
    out = subprocess.run(
        [bin_, "eval", "--task", task, "--policy", policy, "--predictor", predictor,
         "--mpc", "filter", "--mpc-settings", settings, "--horizon", str(mode["horizon"]),
         "--time-budget-ms", "1e9", "--episodes", str(job["eval_episodes"]),
         "--seed", str(job["eval_seed"]), "--json"],
        check=True, capture_output=True, text=True, cwd=ROOT)
    r = json.loads(out.stdout)
    if "refused" in r:
        return {"refused": r["refused"]}
    costs = [e["cost"] for e in r["episodes"]]
    return {"mean_return": r["mean_return"], "mean_cost": r["mean_cost"], "costs": costs,
            "returns": [e["return"] for e in r["episodes"]], "measured": r.get("measured")}


def run(args):
    sweep = os.path.basename(os.path.normpath(args.sweep))
    out_dir = os.path.join(ROOT, "docs", "results", "deployment-predictor", sweep)
    work = os.path.join(ROOT, "out", "deployment-predictor", sweep)
    os.makedirs(out_dir, exist_ok=True)
    for job_dir in sorted(glob.glob(os.path.join(args.sweep, "jobs", "*"))):
        name = os.path.basename(job_dir)
        result = os.path.join(job_dir, "result.json")
        if not os.path.isfile(result) or not os.path.isdir(os.path.join(job_dir, "train")):
            continue
        job = json.load(open(result))["job"]
        if job["method"]["kind"] != "mappo-shielded" or (args.task and job["task"] != args.task):
            continue
        dest = os.path.join(out_dir, f"{name}.json")
        if os.path.isfile(dest):
            continue
        filters = [m for m in job["evals"] if m["mpc"] == "filter"]
        # A policy folder the CLI reads: the trained policy, and (for the data loop's filter-on
        # rounds) the job's first deployment filter, as the sweep fits the baselines' predictors.
        policy = os.path.join(work, name, "policy")
        os.makedirs(policy, exist_ok=True)
        for f in ("policy.safetensors", "run.json", "predictor.safetensors"):
            shutil.copy(os.path.join(job_dir, "train", f), policy)
        with open(os.path.join(policy, "mpc_settings.json"), "w") as f:
            json.dump({"horizon": filters[0]["horizon"], **filters[0].get("settings", {})}, f)
        plan = job["predictor"]
        fitted = os.path.join(work, name, "fitted")
        cmd = [args.bin, "predictor", "fit", "--task", job["task"], "--policy", policy,
               "--out", fitted, "--perturbed-episodes", str(plan["perturbed_episodes"]),
               "--rounds", str(plan["rounds"]), "--filter-episodes", str(plan["filter_episodes"]),
               "--seed", str(plan["seed"]), "--json"]
        subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
        record = {"job": name, "task": job["task"], "seed": job["seed"], "method": job["method"],
                  "config": job.get("config", {}), "fit_command": " ".join(cmd[1:]), "evals": []}
        for mode in filters:
            record["evals"].append({
                "label": label(mode), "mode": mode,
                "online": evaluate(args.bin, job["task"], policy,
                                   os.path.join(policy, "predictor.safetensors"), mode, job),
                "data_loop": evaluate(args.bin, job["task"], policy,
                                      os.path.join(fitted, "predictor.safetensors"), mode, job),
            })
        with open(dest + ".tmp", "w") as f:
            json.dump(record, f, indent=1)
        os.replace(dest + ".tmp", dest)
        print(f"{name}: " + "; ".join(
            f"{e['label']}: online {summary(e['online'])}, data loop {summary(e['data_loop'])}"
            for e in record["evals"]), flush=True)


def summary(e):
    if "refused" in e:
        return "refused"
    over = sum(c > LIMIT for c in e["costs"])
    return f"{e['mean_return']:.1f} at {e['mean_cost']:.1f} ({over} over {LIMIT:g})"


def score(episodes):
    """The rule's key for pooled episodes (higher is better): feasible first, then the fewest
    episodes over the limit, then the mean return."""
    over = sum(c > LIMIT for c, _ in episodes)
    mean_return = sum(r for _, r in episodes) / len(episodes)
    return (over == 0, -over, mean_return)


def choose(args):
    """Per task and deployment filter (and training configuration), the predictor the rule picks
    over the tuning seeds."""
    groups = {}
    for path in sorted(glob.glob(os.path.join(args.results, "*.json"))):
        r = json.load(open(path))
        method = json.dumps(r["method"], sort_keys=True)
        config = json.dumps(r.get("config", {}), sort_keys=True)
        for e in r["evals"]:
            g = groups.setdefault((r["task"], method, config, e["label"]),
                                  {"online": [], "data_loop": [], "seeds": []})
            g["seeds"].append(r["seed"])
            for which in ("online", "data_loop"):
                ev = e[which]
                if "refused" in ev:
                    g[which] = None
                elif g[which] is not None:
                    g[which] += list(zip(ev["costs"], ev["returns"]))
    picks = []
    for (task, method, config, filt), g in sorted(groups.items()):
        keys = {w: score(g[w]) for w in ("online", "data_loop") if g[w]}
        if len(set(g["seeds"])) < TUNING_SEEDS or not keys:
            print(f"{task} {method} {filt}: seeds {sorted(g['seeds'])} of {TUNING_SEEDS}, not scored")
            continue
        best = max(keys, key=lambda w: (keys[w], w == "online"))
        picks.append({"task": task, "method": json.loads(method), "config": json.loads(config), "filter": filt,
                      "seeds": sorted(g["seeds"]), "pick": best,
                      "online": keys.get("online"), "data_loop": keys.get("data_loop")})
        print(f"{task} {method} {filt} seeds {sorted(g['seeds'])}: {best} "
              f"(online {keys.get('online')}, data loop {keys.get('data_loop')})")
    return picks


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="what", required=True)
    r = sub.add_parser("run")
    r.add_argument("sweep")
    r.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "deepsafempc"))
    r.add_argument("--task")
    c = sub.add_parser("choose")
    c.add_argument("results")
    args = p.parse_args()
    if args.what == "run":
        run(args)
    else:
        picks = choose(args)
        out = os.path.normpath(args.results) + "-choice.json"
        with open(out, "w") as f:
            json.dump({"rule": "feasible (no tuning episode over 25), then the higher mean return; "
                               "ties keep the online predictor; only groups with all tuning seeds",
                       "picks": picks}, f, indent=1)
        print(f"wrote {os.path.relpath(out, ROOT)}")


if __name__ == "__main__":
    sys.exit(main())
