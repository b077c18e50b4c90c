#!/usr/bin/env python3
"""Training speed before and after a change, in one sitting of one machine.

    tools/speed_before_after.py --before BIN --before-rev REV --after BIN --after-rev REV \
        [--out docs/results/speed]

BIN is a `deepsafempc` binary built with `cargo build --release` at revision REV (for the
"before", a worktree of that commit: `git worktree add /tmp/base REV` and
`CARGO_TARGET_DIR=/tmp/base-target cargo build --release` in it). The script runs, for each
binary, `bench --envs 1 --repeat 3 --json` (the physics step alone, three rounds alternating) and `bench-train
--iterations 3 --json` plain and `--shield`, then the wall clock of real
`train` runs as a user meets them (start-up, the shield's first predictor fit, refits and
checkpoints included), the two binaries alternating run by run so that a drift of the machine
lands on both. It writes:

    OUT/bench-{before,after}.json, OUT/bench-train-{before,after}.json,
    OUT/bench-train-shield-{before,after}.json
    OUT/train-wall-clock.json   (rendered by tools/tables.py: speed-before-after)
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

# (task, env steps, shielded): the budgets, a few hundred thousand steps each.
RUNS = [
    ("halfcheetah-2x3", 300_000, False),
    ("swimmer-2x1", 300_000, False),
    ("ant-2x4", 150_000, False),
    ("halfcheetah-2x3", 300_000, True),
    ("swimmer-2x1", 300_000, True),
    ("ant-2x4", 150_000, True),
]


def run_json(cmd):
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def train(binary, task, steps, shielded, scratch):
    out = os.path.join(scratch, f"{task}-{steps}-{'shield' if shielded else 'plain'}-{os.getpid()}")
    cmd = [binary, "train", "--task", task, "--steps", str(steps), "--out", out, "--json"]
    if shielded:
        cmd.append("--shield")
    s = run_json(cmd)
    subprocess.run(["rm", "-rf", out], check=True)
    return {"wall_seconds": s["wall_seconds"], "env_steps": s["env_steps"],
            "env_steps_per_s": s["steps_per_second"], "last_return": s["last"]["episode_return"]}


def bench_step(bins, out, rounds=3):
    """`bench --envs 1 --repeat 3` of each binary, alternating for `rounds` rounds so that a
    drift of the machine lands on both; OUT/bench-{label}.json holds every round."""
    runs = {label: [] for label in bins}
    for _ in range(rounds):
        for label, binary in bins.items():
            cmd = [binary, "bench", "--envs", "1", "--repeat", "3", "--json"]
            print(" ".join(cmd), file=sys.stderr)
            runs[label].append(run_json(cmd))
    for label, rs in runs.items():
        with open(os.path.join(out, f"bench-{label}.json"), "w") as f:
            json.dump({"measured": rs[0]["measured"], "rounds": rs}, f, indent=2)
            f.write("\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--before", required=True)
    ap.add_argument("--before-rev", required=True)
    ap.add_argument("--after", required=True)
    ap.add_argument("--after-rev", required=True)
    ap.add_argument("--out", default="docs/results/speed")
    ap.add_argument("--bench-only", action="store_true", help="only the alternating `bench` rounds")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    bins = {"before": a.before, "after": a.after}
    bench_step(bins, a.out)
    if a.bench_only:
        return
    for label, binary in bins.items():
        for shield in (False, True):
            cmd = [binary, "bench-train", "--iterations", "3", "--json"] + (["--shield"] if shield else [])
            print(" ".join(cmd), file=sys.stderr)
            r = run_json(cmd)
            name = f"bench-train{'-shield' if shield else ''}-{label}.json"
            with open(os.path.join(a.out, name), "w") as f:
                json.dump(r, f, indent=2)
                f.write("\n")
            measured = r["measured"]
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for task, steps, shielded in RUNS:
            row = {"task": task, "env_steps": steps, "shield": shielded}
            for label, binary in bins.items():
                print(f"{label}: train --task {task} --steps {steps}{' --shield' if shielded else ''}", file=sys.stderr)
                row[label] = train(binary, task, steps, shielded, scratch)
            rows.append(row)
    measured = dict(measured)
    measured["command"] = "tools/speed_before_after.py (train --task T --steps N [--shield] --json, both binaries alternating)"
    doc = {"measured": measured, "before_rev": a.before_rev, "after_rev": a.after_rev, "runs": rows}
    with open(os.path.join(a.out, "train-wall-clock.json"), "w") as f:
        json.dump(doc, f, indent=2)
        f.write("\n")


if __name__ == "__main__":
    main()
