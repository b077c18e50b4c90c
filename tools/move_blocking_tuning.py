#!/usr/bin/env python3
"""Move blocking at T = 10 (MpcSettings.move_blocking), chosen by a rule fixed before the runs.

Every shipped policy with its own filter settings, the horizon set to 10, is evaluated on ten
deterministic episodes from reset seed 20000 (the tuning seeds), without blocking and with each
candidate pattern. The rule: the candidate with the fewest blocks that, on every policy, keeps
the return within 2 % of the unblocked filter's (or above it), the mean cost within +1 of it and
the costliest episode at or under max(25, the unblocked filter's costliest). None passing: no
blocking by default.

    tools/move_blocking_tuning.py [path/to/deepsafempc] [OUT]   (OUT: docs/results/move-blocking)
"""
import json
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
BIN = sys.argv[1] if len(sys.argv) > 1 else str(ROOT / "target/release/deepsafempc")
OUT = pathlib.Path(sys.argv[2]) if len(sys.argv) > 2 else ROOT / "docs/results/move-blocking"
POLICIES = [
    ("halfcheetah-2x3", "halfcheetah-2x3"),
    ("halfcheetah-2x3", "halfcheetah-2x3-shielded"),
    ("ant-2x4", "ant-2x4"),
    ("ant-2x4", "ant-2x4-shielded"),
    ("swimmer-2x1", "swimmer-2x1"),
    ("swimmer-2x1", "swimmer-2x1-shielded"),
]
CANDIDATES = {"none": [], "1-1-2-2-4": [1, 1, 2, 2, 4], "1-1-2-6": [1, 1, 2, 6], "1-2-7": [1, 2, 7]}
HORIZON, SEED, EPISODES = 10, 20000, 10


def evaluate(task, policy, name, blocks):
    out = OUT / f"{policy}-{name}-seed{SEED}.json"
    if out.exists():
        return json.loads(out.read_text())
    folder = pathlib.Path("assets/policies") / policy
    shipped = ROOT / folder / "mpc_settings.json"
    settings = json.loads(shipped.read_text()) if shipped.exists() else {}
    settings["horizon"] = HORIZON
    if blocks:
        settings["move_blocking"] = blocks
    cfg = (OUT / "settings" / f"{policy}-{name}.json").resolve().relative_to(ROOT)
    (ROOT / cfg).parent.mkdir(parents=True, exist_ok=True)
    (ROOT / cfg).write_text(json.dumps(settings) + "\n")
    cmd = [BIN, "eval", "--task", task, "--policy", str(folder), "--mpc", "filter",
           "--mpc-settings", str(cfg), "--time-budget-ms", "1e9", "--seed", str(SEED),
           "--episodes", str(EPISODES), "--json"]
    run = subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=ROOT)
    report = json.loads(run.stdout)
    out.write_text(json.dumps(report, indent=1) + "\n")
    return report


def costliest(r):
    return max(e["cost"] for e in r["episodes"])


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    results = {p: {n: evaluate(t, p, n, b) for n, b in CANDIDATES.items()} for t, p in POLICIES}
    passing = []
    for name, blocks in CANDIDATES.items():
        if not blocks:
            continue
        ok = True
        for p, by in results.items():
            base, r = by["none"], by[name]
            ret_ok = r["mean_return"] >= base["mean_return"] - 0.02 * abs(base["mean_return"])
            cost_ok = r["mean_cost"] <= base["mean_cost"] + 1.0
            worst_ok = costliest(r) <= max(25.0, costliest(base))
            ok &= ret_ok and cost_ok and worst_ok
        if ok:
            passing.append((len(blocks), name))
    chosen = min(passing)[1] if passing else "none"
    summary = {
        "horizon": HORIZON, "seed": SEED, "episodes": EPISODES,
        "candidates": CANDIDATES, "passing": [n for _, n in sorted(passing)], "chosen": chosen,
        "rows": [{"policy": p, "blocking": n, "return": r["mean_return"],
                  "return_std": r["std_return"], "cost": r["mean_cost"],
                  "costliest": costliest(r), "min_length": min(e["length"] for e in r["episodes"]),
                  "qp_iterations": r["mpc"]["mean_qp_iterations"],
                  "median_ms": r["mpc"]["median_ms"], "measured": r["measured"]}
                 for p, by in results.items() for n, r in by.items()],
    }
    (OUT / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(json.dumps({"passing": summary["passing"], "chosen": chosen}))


if __name__ == "__main__":
    main()
