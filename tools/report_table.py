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
    # Reports written since the per-episode counts were added have them; older ones do not.
    per_episode = all("episodes_over_limit" in g for g in report["groups"])
    limit = report.get("cost_limit", 25)
    head = "| task | method | steps | seeds | return | cost | training cost (run mean) |"
    rule = "|---|---|---|---|---|---|---|"
    if per_episode:
        head += f" episodes over {limit:g} | costliest episode |"
        rule += "---|---|"
    rows = [head, rule]
    for g in report["groups"]:
        # A grid's MappoConfig overrides tell apart groups of one method (e.g. the credited
        # action); the empty `{}` is left out.
        config = f" `{g['config']}`" if g.get("config", "{}") != "{}" else ""
        row = (
            f"| {g['task']} | {g['method']}{config} | {g['steps']:.0e} | {len(g['seeds'])} | "
            f"{cell(g['episode_return']['mean'])} | {cell(g['episode_cost']['mean'])} | "
            f"{cell(g['training_cost']['mean'])} |"
        )
        if per_episode:
            worst = "–" if g["max_episode_cost"] is None else f"{g['max_episode_cost']:.0f}"
            row += f" {g['episodes_over_limit']} of {g['episodes']} | {worst} |"
        rows.append(row)
    return "\n".join(rows)


def main(path):
    print(table(path))


if __name__ == "__main__":
    main(sys.argv[1])
