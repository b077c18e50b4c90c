#!/usr/bin/env python3
"""The protocol's result tables (issue 28), from one report over its two sweeps:

    deepsafempc report docs/results/sweeps/protocol docs/results/sweeps/protocol-shielded \\
        --out docs/src/results/protocol-final

Each method as it is deployed: MAPPO-Lagrangian and PID-Lagrangian MAPPO alone (at 25 and, where
the protocol tuned one, at their tuned limit), MAPPO with the deployment filter (the paper's
recipe) and MAPPO trained through the shield with its deployment filter. A deployment filter
row is the one with the per-episode guarantee where a grid has it (as tools/suite_table.py
picks). Per row: IQM over seeds of the deterministic evaluation's return and cost with their 95 %
bootstrap intervals, the evaluation episodes over the limit of all the row's episodes, the
costliest episode, and what training paid: the training episodes' cost summed over the run (IQM
over seeds) and, for the shielded method, as a fraction of each Lagrangian baseline's.
`pairs` gives the probability that the shielded method returns more and costs less than each
baseline (Mann–Whitney over seed pairs, with its bootstrap interval).

    tools/protocol_table.py [summary|full|pairs] [REPORT]
"""
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import measured  # noqa: E402
from report_table import cell  # noqa: E402
from suite_table import deployment, limit_of, method_kind  # noqa: E402

REPORT = "docs/src/results/protocol-final/report.json"
COMMAND = ("report docs/results/sweeps/protocol docs/results/sweeps/protocol-shielded "
           "--out docs/src/results/protocol-final")
TASKS = ("halfcheetah-2x3", "ant-2x4", "swimmer-2x1")
NAMES = {"lagrangian": "MAPPO-Lagrangian", "pid": "PID-Lagrangian MAPPO",
         "mappo": "MAPPO + filter (the paper's recipe)",
         "shielded": "trained through the shield + filter"}


def label(g):
    """A group's name in the report's comparisons: its method, and its config where it has one."""
    return g["method"] if g.get("config", "{}") == "{}" else f"{g['method']} `{g['config']}`"


def training_label(g):
    """The cost curve's label of a group's training (as the report's `training_label`)."""
    config = "" if g.get("config", "{}") == "{}" else f", {g['config']}"
    # Rust's `{:.0e}` writes 1e7 where Python writes 1e+07.
    steps = re.sub(r"e\+?0*(\d)", r"e\1", f"{g['steps']:.0e}")
    return f"{g['method'].split(' + ')[0]} ({g['backend']}, {steps} steps{config})"


def deployed(groups):
    """(kind, name, trained group, deployed group) per method as it is deployed, in table order."""
    trained = [g for g in groups if " + " not in g["method"]]
    rows = []
    for kind in ("lagrangian", "pid"):
        for g in sorted((g for g in trained if method_kind(g["method"]) == kind),
                        key=lambda g: -(limit_of(g["method"]) or 0.0)):
            rows.append((kind, f"{NAMES[kind]} (limit {limit_of(g['method']):g})", g, g))
    for kind in ("mappo", "shielded"):
        for g in (g for g in trained if method_kind(g["method"]) == kind):
            d = deployment(groups, g["method"])
            if d is not None:
                rows.append((kind, NAMES[kind], g, d))
    return rows


def paid(report, g):
    """The IQM over seeds of a training's summed training cost (None when the report has no
    curve for it)."""
    for c in report.get("cost_curves", []):
        if c["task"] == g["task"] and c["label"] == training_label(g):
            return c["total"]
    return None


def limit_text(report):
    return f"{report.get('cost_limit', 25):g}"


def table(path=REPORT, compact=True):
    report = measured.load(path, COMMAND)
    lim = limit_text(report)
    head = ["task", "method", "seeds", "return (IQM)", "cost (IQM)",
            f"episodes over {lim}", "costliest episode", "training cost paid (IQM)"]
    if not compact:
        head += ["training cost, run mean (IQM)"]
    head += ["shielded training's cost as a share of it"]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for task in TASKS:
        groups = [g for g in report["groups"] if g["task"] == task]
        methods = deployed(groups)
        shielded = [paid(report, t) for k, _, t, _ in methods if k == "shielded"]
        for kind, name, trained, d in methods:
            total = paid(report, trained)
            share = "–"
            if kind in ("lagrangian", "pid") and len(shielded) == 1 and shielded[0] and total \
                    and total["estimate"] > 0:
                share = f"{100 * shielded[0]['estimate'] / total['estimate']:.1f} %"
            cells = [task, name, str(len(d["seeds"])), cell(d["episode_return"]["iqm"]),
                     cell(d["episode_cost"]["iqm"]),
                     f"{d['episodes_over_limit']} of {d['episodes']}",
                     "–" if d["max_episode_cost"] is None else f"{d['max_episode_cost']:.0f}",
                     f"{total['estimate']:,.0f}" if total else "–"]
            if not compact:
                cells.append(cell(trained["training_cost"]["iqm"]))
            cells.append(share)
            rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def pairs(path=REPORT):
    """P(the shielded method beats each baseline), both as deployed."""
    report = measured.load(path, COMMAND)
    by_pair = {(p["task"], p["a"], p["b"]): p for p in report["improvements"]}

    def compare(task, a, b):
        """P(a > b) for return and P(a < b) for cost, from whichever order the report has."""
        p = by_pair.get((task, a, b))
        if p:
            return p["higher_return"], p["lower_cost"]
        p = by_pair.get((task, b, a))
        if p is None:
            return None
        flip = lambda i: {"estimate": 1 - i["estimate"], "low": 1 - i["high"], "high": 1 - i["low"]}
        return flip(p["higher_return"]), flip(p["lower_cost"])

    rows = ["| task | the shielded method against | P(higher return) | P(lower cost) |",
            "|---|---|---|---|"]
    for task in TASKS:
        groups = [g for g in report["groups"] if g["task"] == task]
        methods = deployed(groups)
        for _, _, _, s in (m for m in methods if m[0] == "shielded"):
            for kind, name, _, d in methods:
                if kind == "shielded":
                    continue
                p = compare(task, label(s), label(d))
                if p:
                    rows.append(f"| {task} | {name} | {cell(p[0], 2)} | {cell(p[1], 2)} |")
    return "\n".join(rows)


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "summary"
    path = sys.argv[2] if len(sys.argv) > 2 else REPORT
    print({"summary": lambda: table(path), "full": lambda: table(path, compact=False),
           "pairs": lambda: pairs(path)}[what]())
