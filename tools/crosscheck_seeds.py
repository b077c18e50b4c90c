#!/usr/bin/env python3
"""Pointwise agreement with MuJoCo 3.17 on fresh sequences: `crosscheck --seed S` for many seeds
(noisy reset, ChaCha8 random actions; none of them in the reference files), each build named.

    tools/crosscheck_seeds.py --build LABEL=BIN [--build LABEL=BIN ...] [--seeds 0-29] \
        [--out docs/results/crosscheck-fresh-seeds.json]

BIN is a `--features mujoco` build. Per build, task and seed the JSON keeps the fresh run's max
|qpos error| over 20 and over 100 control steps (tools/tables.py: crosscheck-fresh renders the
first build). Runs one after another: about 5 s per seed and build.
"""
import argparse
import json
import subprocess
import tempfile


def seeds(text):
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def one_build(binary, seed_list):
    runs, measured = [], None
    with tempfile.TemporaryDirectory() as svg_dir:
        for seed in seed_list:
            out = subprocess.run([binary, "crosscheck", "--seed", str(seed), "--json", "--out-dir", svg_dir],
                                 check=True, capture_output=True, text=True).stdout
            data = json.loads(out)
            if measured is None:
                measured = dict(data["measured"], command="deepsafempc crosscheck --seed S --json")
            for r in data["runs"]:
                if r["run"].startswith("fresh"):
                    runs.append({"task": r["task"], "seed": seed, "max_qpos_err_20": r["max_qpos_err_20"],
                                 "max_qpos_err_100": r["max_qpos_err_100"]})
    return {"measured": measured, "runs": runs}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", action="append", required=True, help="LABEL=BIN")
    ap.add_argument("--seeds", default="0-29")
    ap.add_argument("--out", default="docs/results/crosscheck-fresh-seeds.json")
    a = ap.parse_args()
    builds = []
    for spec in a.build:
        label, _, binary = spec.partition("=")
        builds.append({"label": label, **one_build(binary, seeds(a.seeds))})
    with open(a.out, "w") as f:
        json.dump({"command": "tools/crosscheck_seeds.py " + " ".join(f"--build {b}" for b in a.build)
                   + f" --seeds {a.seeds}", "targets": {"steps_20": 1e-4, "steps_100": 1e-3},
                   "builds": builds}, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
