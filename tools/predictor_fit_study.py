#!/usr/bin/env python3
"""How the predictor's fit depends on two choices: which action a row holds (as recorded by
earlier builds, the proposed action where the filter passed it, or as the physics applied it,
clamped to the ctrlrange), and Adam's first step size (`lr` 3e-3, the earlier default, or 1e-2).
Each arm is fitted at the online refit's budget (15 epochs, patience 4: `ShieldConfig`'s
default) and at the offline fit's (60 epochs, patience 8: `PredictorConfig`'s), on one tuning
run's buffer D per task (seed 100 of the protocol's tuning sweep), then scored with
`predictor eval` on another run's buffer (seed 101, actions as applied): rows of another
training run, so the score is the error on data the fit never saw. `raw` rows are trained with
`predictor train --raw-actions`; the study picks no setting by itself, the changelog says what
changed.

Writes docs/results/predictor-fit/<task>-<actions>-lr<lr>-e<epochs>.json (the `predictor eval`
JSON plus the training's best epoch) and index.json; tools/tables.py renders `predictor-fit`.

    tools/predictor_fit_study.py [path/to/deepsafempc] [tuning jobs folder]
"""
import glob
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
OUT = os.path.join("docs", "results", "predictor-fit")
TASKS = {
    # One shielded tuning configuration per task: the first of select_shield_config's candidates
    # whose runs keep their buffer D.
    "halfcheetah-2x3": "halfcheetah-2x3-mappo-shielded-b1-budget_margin_fraction=null-margin_fraction=0.1-s{seed}-*",
    "ant-2x4": "ant-2x4-mappo-shielded-b1-budget_margin_fraction=null-horizon=2-margin_fraction=0.1-s{seed}-*",
    "swimmer-2x1": "swimmer-2x1-mappo-shielded-b0.05-budget_margin_fraction=0.15-margin_fraction=0.4-s{seed}-*",
}
ARMS = [(actions, lr, epochs, patience)
        for actions in ("raw", "applied")
        for lr in (0.003, 0.01)
        for epochs, patience in ((15, 4), (60, 8))]


def buffer(jobs, task, seed):
    """The buffer D of the first round's job (no grid overrides: the second round's jobs share
    the folder label and differ in their hash and `config`)."""
    pattern = os.path.join(jobs, TASKS[task].format(seed=seed))
    found = [d for d in sorted(glob.glob(pattern))
             if json.load(open(os.path.join(d, "job.json"))).get("config", {}) == {}
             and os.path.exists(os.path.join(d, "train", "transitions.safetensors"))]
    if len(found) != 1:
        sys.exit(f"{len(found)} first-round jobs with a buffer D match {pattern}: expected one")
    return os.path.relpath(os.path.join(found[0], "train", "transitions.safetensors"), ROOT)


def run_json(cmd):
    out = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def main(argv):
    binary = argv[1] if len(argv) > 1 else "target/release/deepsafempc"
    jobs = argv[2] if len(argv) > 2 else "out/sweeps/protocol-tuning/jobs"
    os.makedirs(os.path.join(ROOT, OUT), exist_ok=True)
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for task in TASKS:
            train, held_out = buffer(jobs, task, 100), buffer(jobs, task, 101)
            for actions, lr, epochs, patience in ARMS:
                name = f"{task}-{actions}-lr{lr:g}-e{epochs}"
                cfg = os.path.join(tmp, f"{name}.json")
                with open(cfg, "w") as f:
                    json.dump({"lr": lr, "patience": patience}, f)
                model = os.path.join(tmp, name, "predictor.safetensors")
                fit = run_json([binary, "predictor", "train", "--transitions", train, "--out", model,
                                "--epochs", str(epochs), "--config", cfg, "--json"]
                               + (["--raw-actions"] if actions == "raw" else []))
                score = run_json([binary, "predictor", "eval", "--model", model,
                                  "--transitions", held_out, "--k", "1", "--json"])
                score["fit"] = {"best_epoch": fit["best_epoch"], "epochs": epochs, "best": fit["best"],
                                "config": fit["config"], "train_rows": fit["train_rows"]}
                file = f"{name}.json"
                with open(os.path.join(ROOT, OUT, file), "w") as f:
                    json.dump(score, f, indent=1)
                runs.append({"task": task, "actions": actions, "lr": lr, "epochs": epochs,
                             "train": train, "held_out": held_out, "file": file})
                print(f"{name}: held-out velocity RMSE {score['velocity_rmse']:.4f}", file=sys.stderr)
    with open(os.path.join(ROOT, OUT, "index.json"), "w") as f:
        json.dump({"command": "tools/predictor_fit_study.py", "runs": runs}, f, indent=1)


if __name__ == "__main__":
    main(sys.argv)
