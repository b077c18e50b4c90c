#!/usr/bin/env python3
"""What training through the shield costs against plain training, two ways.

    tools/shield_overhead.py runs BIN [--rounds 2] [--out docs/results/speed/shield-overhead.json]
    tools/shield_overhead.py sweep DIR [--out docs/results/speed/shield-overhead-tuning.json]

`runs`: the wall clock `train --json` reports (its iterations, the shield's first predictor fit,
refits and checkpoints; not the process start-up), per task plain, `--shield` (refits from scratch,
the default) and `--shield --warm-refit-epochs 3`, the three alternating run by run, `--rounds`
rounds, seed 0, at the budgets of the Speed chapter's other wall-clock tables (300k env steps;
the Ant 150k). Short runs start from an untrained policy, which rarely nears the velocity limit,
so the filter is seldom at work in them.

`sweep`: the protocol's tuning runs (DIR: `out/sweeps/protocol-tuning`, 2e6 env steps each, seeds
100–102; the finished ones), per job the seconds its `metrics.jsonl` books to each part of an
iteration (its wall clock is the iterations' own, without checkpoint saves): physics,
inference, learning (what plain training pays), the filter in the rollout and the predictor's
refits (what the shield adds). Those runs shared the machine with other work, so their
seconds do not compare across jobs: each run's shares are the figures to read.
"""
import argparse
import glob
import json
import os
import subprocess
import sys
import tempfile


RUNS = [("halfcheetah-2x3", 300_000), ("swimmer-2x1", 300_000), ("ant-2x4", 150_000)]
ARMS = {"plain": [], "shield": ["--shield"], "shield-warm3": ["--shield", "--warm-refit-epochs", "3"]}


def train(binary, task, steps, flags, scratch):
    out = os.path.join(scratch, f"{task}-{steps}-{len(flags)}")
    cmd = [binary, "train", "--task", task, "--steps", str(steps), "--out", out, "--json", *flags]
    s = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    subprocess.run(["rm", "-rf", out], check=True)
    return {"wall_seconds": s["wall_seconds"], "env_steps": s["env_steps"],
            "env_steps_per_s": s["env_steps"] / s["wall_seconds"], "command": " ".join(cmd[1:6] + flags)}


def runs(args):
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for task, steps in RUNS:
            for r in range(args.rounds):
                for arm, flags in ARMS.items():
                    t = train(args.binary, task, steps, flags, scratch)
                    rows.append({"task": task, "arm": arm, "round": r + 1, **t})
                    print(f"{task} {arm} round {r + 1}: {t['env_steps_per_s']:,.0f} env steps/s", file=sys.stderr)
    # The machine record of this binary (any measured command writes one), named for this script.
    probe = [args.binary, "bench-mpc", "--task", "swimmer-2x1", "--horizons", "1", "--steps", "1", "--train-rows", "0", "--json"]
    machine = json.loads(subprocess.run(probe, check=True, capture_output=True, text=True).stdout)["measured"]
    machine["command"] = "tools/shield_overhead.py runs (train --task T --steps N [--shield [--warm-refit-epochs 3]] --json, alternating)"
    return {"measured": machine, "runs": rows}


def sweep(args):
    jobs = []
    for j in sorted(glob.glob(os.path.join(args.dir, "jobs", "*"))):
        metrics = os.path.join(j, "train", "metrics.jsonl")
        if not (os.path.exists(os.path.join(j, "result.json")) and os.path.exists(metrics)):
            continue
        with open(os.path.join(j, "job.json")) as f:
            job = json.load(f)
        if job["method"]["kind"] != "mappo-shielded":
            continue
        with open(metrics) as f:
            lines = [json.loads(line) for line in f]
        total = lambda k: sum(line.get(k) or 0.0 for line in lines)
        jobs.append({
            "job": os.path.basename(j), "task": job["task"], "seed": job["seed"], "env_steps": lines[-1]["env_steps"],
            "method": job["method"], "config": job.get("config", {}),
            "warm_refit_epochs": job["method"].get("warm_refit_epochs"),
            "wall_seconds": sum((line["env_steps"] - (prev["env_steps"] if prev else 0)) / line["steps_per_second"]
                                for prev, line in zip([None] + lines[:-1], lines)),
            **{k: total(f"time_{k}") for k in ("physics", "inference", "learning", "filter", "predictor")},
        })
    return {"source": args.dir, "jobs": jobs}


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="mode", required=True)
    r = sub.add_parser("runs")
    r.add_argument("binary")
    r.add_argument("--rounds", type=int, default=2)
    r.add_argument("--out", default="docs/results/speed/shield-overhead.json")
    s = sub.add_parser("sweep")
    s.add_argument("dir")
    s.add_argument("--out", default="docs/results/speed/shield-overhead-tuning.json")
    args = p.parse_args()
    result = runs(args) if args.mode == "runs" else sweep(args)
    with open(args.out, "w") as f:
        json.dump(result, f, indent=1)
        f.write("\n")
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
