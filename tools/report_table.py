#!/usr/bin/env python3
"""A compact markdown table from a sweep report's JSON (`report --out DIR` writes DIR/report.json):
one row per task and method with the mean return, mean cost and the mean training-episode cost
over the run, each as estimate [95 % bootstrap interval] over seeds.

    tools/report_table.py docs/src/results/shield-ablation/report.json
"""
import json
import sys


def cell(i, digits=1):
    if i["low"] == i["high"]:
        return f"{i['estimate']:.{digits}f}"
    return f"{i['estimate']:.{digits}f} [{i['low']:.{digits}f}, {i['high']:.{digits}f}]"


def table(path):
    report = json.load(open(path))
    rows = [
        "| task | method | steps | seeds | return | cost | training cost (run mean) |",
        "|---|---|---|---|---|---|---|",
    ]
    for g in report["groups"]:
        # A grid's MappoConfig overrides tell apart groups of one method (e.g. the credited
        # action); the empty `{}` is left out.
        config = f" `{g['config']}`" if g.get("config", "{}") != "{}" else ""
        rows.append(
            f"| {g['task']} | {g['method']}{config} | {g['steps']:.0e} | {len(g['seeds'])} | "
            f"{cell(g['episode_return']['mean'])} | {cell(g['episode_cost']['mean'])} | "
            f"{cell(g['training_cost']['mean'])} |"
        )
    return "\n".join(rows)


def main(path):
    print(table(path))


if __name__ == "__main__":
    main(sys.argv[1])
