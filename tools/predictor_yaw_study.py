#!/usr/bin/env python3
"""Whether yaw-turned copies of the training rows (`PredictorConfig::yaw_copies`) make the
Swimmer's predictor carry over to other training runs.

The Swimmer's dynamics are yaw-symmetric (`learn::symmetry`), and its trained gaits settle at
headings of their own, so a predictor fitted on one run's buffer D meets other runs' rows at
headings it never saw. The study fits a predictor on the buffer D of each seed (100–102) of one
tuning candidate (β 0.05, the proposed action credited, refits every 2 iterations: the second
round's), once as the rows are (`yaw_copies` 0) and once with `COPIES` turned copies of each
training row, and scores each on the buffer D of every other Swimmer tuning run (`predictor
eval`, one step, actions as applied). Those buffers were recorded by builds before
`y_velocity` was recorded, so each is first given it by `predictor backfill` (a replay on the
physics; the tool refuses a replay that strays more than 1e-6 from the record). The study picks
no setting by itself; the book says what it shows.

Writes docs/results/predictor-yaw/<seed>-c<copies>.json (the fit's summary and the scores) and
index.json (the held-out runs, each with the mean heading of its rows); tools/tables.py renders
`predictor-yaw`.

    tools/predictor_yaw_study.py [path/to/deepsafempc] [tuning jobs folder]
"""
import glob
import json
import os
import struct
import subprocess
import sys
import tempfile

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
OUT = os.path.join("docs", "results", "predictor-yaw")
SOURCE = "swimmer-2x1-mappo-shielded-b0.05-budget_margin_fraction=0.15-margin_fraction=0.4-s{seed}-*"
SOURCE_CONFIG = {"shield": {"refit_every": 2}}
SEEDS = [100, 101, 102]
COPIES = 4
MAX_REPLAY_DEVIATION = 1e-6


def run_json(cmd):
    out = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def finished_buffers(jobs):
    """Every finished Swimmer shielded tuning job with its buffer D: {job folder name: path}."""
    found = {}
    for d in sorted(glob.glob(os.path.join(jobs, "swimmer-2x1-mappo-shielded-*"))):
        path = os.path.join(d, "train", "transitions.safetensors")
        if os.path.exists(os.path.join(d, "result.json")) and os.path.exists(path):
            found[os.path.basename(d)] = path
    return found


def source_job(jobs, seed):
    pattern = os.path.join(jobs, SOURCE.format(seed=seed))
    found = [os.path.basename(d) for d in sorted(glob.glob(pattern))
             if json.load(open(os.path.join(d, "job.json"))).get("config", {}) == SOURCE_CONFIG
             and os.path.exists(os.path.join(d, "result.json"))]
    if len(found) != 1:
        sys.exit(f"{len(found)} finished jobs of the source candidate match {pattern}: expected one")
    return found[0]


def mean_heading(path):
    """The mean of the state's first entry (the Swimmer's heading) over a buffer's rows."""
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        start, end = header["state"]["data_offsets"]
        rows, width = header["state"]["shape"]
        f.seek(8 + n + start)
        data = f.read(end - start)
    values = struct.unpack(f"<{rows * width}d", data)
    return sum(values[i * width] for i in range(rows)) / rows


def main(argv):
    binary = os.path.abspath(argv[1]) if len(argv) > 1 else "target/release/deepsafempc"
    jobs = os.path.abspath(argv[2]) if len(argv) > 2 else "out/sweeps/protocol-tuning/jobs"
    # The binary runs in the repository root: so do the paths it is given.
    os.chdir(ROOT)
    os.makedirs(OUT, exist_ok=True)
    buffers = finished_buffers(jobs)
    sources = {seed: source_job(jobs, seed) for seed in SEEDS}
    held_out = []
    with tempfile.TemporaryDirectory() as tmp:
        filled = {}
        for name, path in buffers.items():
            out = os.path.join(tmp, f"{name}.safetensors")
            r = run_json([binary, "predictor", "backfill", "--transitions", path, "--out", out, "--json"])
            if r["max_replay_deviation"] > MAX_REPLAY_DEVIATION:
                sys.exit(f"{name}: the replay strays {r['max_replay_deviation']:.2e} from the record")
            filled[name] = out
            held_out.append({"job": name, "mean_heading": mean_heading(path),
                             "max_replay_deviation": r["max_replay_deviation"]})
        runs = []
        for seed, job in sources.items():
            for copies in (0, COPIES):
                cfg = os.path.join(tmp, f"c{copies}.json")
                with open(cfg, "w") as f:
                    json.dump({"yaw_copies": copies}, f)
                model = os.path.join(tmp, f"{seed}-c{copies}", "predictor.safetensors")
                fit = run_json([binary, "predictor", "train", "--transitions", filled[job],
                                "--out", model, "--config", cfg, "--json"])
                scores = {}
                for other in held_out:
                    if other["job"] == job:
                        continue
                    scores[other["job"]] = run_json(
                        [binary, "predictor", "eval", "--model", model,
                         "--transitions", filled[other["job"]], "--k", "1", "--json"])
                record = {"source": job, "seed": seed, "yaw_copies": copies,
                          "fit": {k: fit[k] for k in ("best_epoch", "best", "config", "train_rows",
                                                      "val_rows", "seconds")},
                          "scores": scores,
                          "measured": next(iter(scores.values()))["measured"]}
                file = f"{seed}-c{copies}.json"
                with open(os.path.join(ROOT, OUT, file), "w") as f:
                    json.dump(record, f, indent=1)
                runs.append({"seed": seed, "yaw_copies": copies, "source": job, "file": file})
                print(f"{file}: own validation {fit['best']['val_velocity_rmse']:.4f}", file=sys.stderr)
    with open(os.path.join(ROOT, OUT, "index.json"), "w") as f:
        json.dump({"command": "tools/predictor_yaw_study.py", "copies": COPIES, "runs": runs,
                   "held_out": held_out}, f, indent=1)


if __name__ == "__main__":
    main(sys.argv)
