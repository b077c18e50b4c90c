#!/usr/bin/env python3
"""Refits from scratch against warm-started refits of `train --shield`, from the runs' own
records.

    tools/warm_refits.py --run BIN [--steps 1000000] [--tasks halfcheetah-2x3,swimmer-2x1] \
        [--epochs 2] --dir DIR [--out docs/results/speed/warm-refits.json]
    tools/warm_refits.py --from DIR... [--out ...]

With --run, trains each task twice with BIN (`train --task T --steps N --shield`, then the
same with `--warm-refit-epochs K`, seed 0) into DIR, one run after the other; with --from, reads
run folders already trained so. Either way the JSON holds, per run, what its `run.json` and
`metrics.jsonl` say: the validation velocity RMSE after each refit, the return and cost of the
last iteration's episodes, and the sum of every training episode's cost (rendered by
tools/tables.py: warm-refits).
"""
import argparse
import json
import os
import subprocess


def summary(folder):
    with open(os.path.join(folder, "run.json")) as f:
        run = json.load(f)
    with open(os.path.join(folder, "metrics.jsonl")) as f:
        m = [json.loads(line) for line in f if line.strip()]
    fits = [x for x in m if x.get("time_predictor")]
    last = m[-1]
    return {
        "task": run["task"],
        "seed": run["seed"],
        "env_steps": last["env_steps"],
        "warm_refit_epochs": run["config"]["shield"].get("warm_refit_epochs"),
        "refit_epochs": run["config"]["shield"]["predictor"]["epochs"],
        "refits": len(fits),
        "val_velocity_rmse_after_each_refit": [x["predictor_velocity_rmse"] for x in fits],
        "last_return": last["episode_return"],
        "last_cost": last["episode_cost"],
        "training_cost_sum": sum((x.get("episode_cost") or 0.0) * x["episodes"] for x in m),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", help="the deepsafempc binary to train with")
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--tasks", default="halfcheetah-2x3,swimmer-2x1")
    ap.add_argument("--epochs", type=int, default=2)
    ap.add_argument("--dir", help="where --run writes its run folders")
    ap.add_argument("--from", dest="folders", nargs="*", default=[])
    ap.add_argument("--out", default="docs/results/speed/warm-refits.json")
    a = ap.parse_args()
    folders = list(a.folders)
    if a.run:
        for task in a.tasks.split(","):
            for warm in (None, a.epochs):
                out = os.path.join(a.dir, f"{task}-{'warm' + str(warm) if warm else 'scratch'}")
                cmd = [a.run, "train", "--task", task, "--steps", str(a.steps), "--shield", "--out", out]
                if warm:
                    cmd += ["--warm-refit-epochs", str(warm)]
                subprocess.run(cmd, check=True, capture_output=True)
                folders.append(out)
    doc = {
        "command": "tools/warm_refits.py (train --task T --steps N --shield [--warm-refit-epochs K], seed 0)",
        "runs": [summary(f) for f in folders],
    }
    with open(a.out, "w") as f:
        json.dump(doc, f, indent=2)
        f.write("\n")


if __name__ == "__main__":
    main()
