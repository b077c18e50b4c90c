#!/usr/bin/env python3
"""The README's headline table, rendered from the shipped shielded policies' own evaluations
(`assets/policies/<task>-shielded/eval_filter.json` and `eval.json`, written by
`tools/ship_shielded.sh`: `eval --mpc filter|off --episodes 10 --seed 50000 --json`).

    tools/shielded_table.py                  print the table
    tools/shielded_table.py --write FILE     replace the table between FILE's markers
    tools/shielded_table.py --check FILE     exit 1 if FILE's table differs from the JSON (CI)
"""
import json
import os
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
TASKS = [("halfcheetah-2x3", "HalfCheetah 2x3"), ("ant-2x4", "Ant 2x4"), ("swimmer-2x1", "Swimmer 2x1")]
BEGIN, END = "<!-- shielded-table:begin -->", "<!-- shielded-table:end -->"


def load(task, name):
    path = os.path.join(ROOT, "assets", "policies", f"{task}-shielded", name)
    with open(path) as f:
        return json.load(f)


def settings(task):
    with open(os.path.join(ROOT, "assets", "policies", f"{task}-shielded", "mpc_settings.json")) as f:
        s = json.load(f)
    return ", ".join(f"{k} {json.dumps(v)}" for k, v in s.items())


def table():
    rows = [
        "| task | policy + deployment filter | return | cost (max episode) | episode length (min) | MPC median / p99 ms | without the filter: return / cost |",
        "|---|---|---|---|---|---|---|",
    ]
    for task, name in TASKS:
        on, off = load(task, "eval_filter.json"), load(task, "eval.json")
        costs = [e["cost"] for e in on["episodes"]]
        lengths = [e["length"] for e in on["episodes"]]
        rows.append(
            f"| {name} | `{task}-shielded` ({settings(task)}) | **{on['mean_return']:.1f} ± {on['std_return']:.1f}** | "
            f"**{on['mean_cost']:.1f}** ({max(costs):g}) | {on['mean_length']:.0f} ({min(lengths)}) | "
            f"{on['mpc']['median_ms']:.2f} / {on['mpc']['p99_ms']:.2f} | {off['mean_return']:.1f} / {off['mean_cost']:.1f} |"
        )
    return "\n".join(rows)


def replaced(text):
    if BEGIN not in text or END not in text:
        sys.exit(f"markers {BEGIN} … {END} not found")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{table()}\n{END}{tail}"


def main(argv):
    if len(argv) == 1:
        print(table())
        return
    mode, path = argv[1], argv[2]
    with open(path) as f:
        text = f.read()
    new = replaced(text)
    if mode == "--write":
        with open(path, "w") as f:
            f.write(new)
    elif mode == "--check":
        if new != text:
            sys.exit(f"{path}: the shielded policies' table differs from their eval JSON; run tools/shielded_table.py --write {path}")
        print(f"{path}: table matches the JSON")
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main(sys.argv)
