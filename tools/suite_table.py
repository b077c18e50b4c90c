#!/usr/bin/env python3
"""The suite's reference table: every Safety-Gymnasium multi-agent velocity task × the four
methods (MAPPO, MAPPO-Lagrangian, PID-Lagrangian MAPPO, MAPPO trained through the shield), each
row from the sweep reports that hold it:

    docs/src/results/protocol/report.json            the paper's three tasks, baselines
    docs/src/results/protocol-shielded/report.json   the paper's three tasks, shielded
    docs/src/results/suite/report.json               the five other tasks, all four methods

(`report <sweep folder> --out docs/src/results/<name>`). The task list is `deepsafempc tasks
--json`'s (docs/results/tasks.json). A task or method whose runs have not finished has no row;
the table's last line names them. A Lagrangian baseline run at more than one limit (the
protocol's 25 and, where it missed, its tuned limit) has a row per limit.

    tools/suite_table.py
"""
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import measured  # noqa: E402
from report_table import cell  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REPORTS = ("protocol", "protocol-shielded", "suite")
METHODS = (("mappo", "MAPPO"), ("lagrangian", "MAPPO-Lagrangian"),
           ("pid", "PID-Lagrangian MAPPO"), ("shielded", "MAPPO through the shield"))


def method_kind(name):
    """The method a report group's training belongs to (its name before any ` + filter`)."""
    trained = name.split(" + ")[0]
    if trained.startswith("mappo-shielded"):
        return "shielded"
    if trained.startswith("mappo-pidlag"):
        return "pid"
    if trained.startswith("mappo-lag"):
        return "lagrangian"
    return "mappo" if trained == "mappo" else None


def limit_of(name):
    """A Lagrangian group's cost limit (`mappo-lag25`, `mappo-pidlag15`), `None` for others."""
    trained = name.split(" + ")[0]
    for prefix in ("mappo-pidlag", "mappo-lag"):
        if trained.startswith(prefix):
            try:
                return float(trained[len(prefix):])
            except ValueError:
                return None
    return None


def deployment(groups, trained):
    """The deployment-filter evaluation of the training named `trained`: the one with the
    per-episode guarantee where a grid has it, else its only filter."""
    filtered = [g for g in groups if g["method"].startswith(trained + " + filter")]
    guaranteed = [g for g in filtered if "episode_guarantee" in g["method"]]
    pick = guaranteed or filtered
    return pick[0] if len(pick) == 1 else None


def groups_by_task():
    out = {}
    for name in REPORTS:
        path = os.path.join(ROOT, "docs", "src", "results", name, "report.json")
        if not os.path.isfile(path):
            continue
        for g in measured.load(path, f"report … --out docs/src/results/{name}")["groups"]:
            out.setdefault(g["task"], []).append(g)
    return out


def table():
    tasks = [t["task"] for t in measured.load("docs/results/tasks.json", "deepsafempc tasks --json")["tasks"]]
    by_task = groups_by_task()
    rows = ["| task | method | env steps | seeds | return | cost | training-episode cost | "
            "with the deployment filter: return | cost |",
            "|---|---|---|---|---|---|---|---|---|"]
    missing = {}  # task → the methods without a finished training
    for task in tasks:
        groups = by_task.get(task, [])
        for kind, label in METHODS:
            trained = [g for g in groups if " + " not in g["method"] and method_kind(g["method"]) == kind]
            if not trained:
                missing.setdefault(task, []).append(label)
            for g in sorted(trained, key=lambda g: limit_of(g["method"]) or 0.0, reverse=True):
                limit = limit_of(g["method"])
                name = label + (f" (limit {limit:g})" if limit is not None else "")
                d = deployment(groups, g["method"])
                filt = (f"{cell(d['episode_return']['mean'])} | {cell(d['episode_cost']['mean'])}"
                        if d else "– | –")
                rows.append(f"| {task} | {name} | {g['steps']:.0e} | {len(g['seeds'])} | "
                            f"{cell(g['episode_return']['mean'])} | {cell(g['episode_cost']['mean'])} | "
                            f"{cell(g['training_cost']['mean'])} | {filt} |")
    note = ("Mean over seeds [95 % bootstrap interval]; evaluation on 10 episodes of reset seeds "
            "50000–50009, deterministic policy; training-episode cost is the mean cost of the "
            "run's training episodes.")
    if missing:
        unfinished = [f"{task} ({'all four methods' if len(m) == len(METHODS) else ', '.join(m)})"
                      for task, m in missing.items()]
        note += " Not finished yet: " + "; ".join(unfinished) + "."
    return "\n".join(rows) + "\n\n" + note


if __name__ == "__main__":
    print(table())
