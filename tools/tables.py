#!/usr/bin/env python3
"""Every generated table in the README and the book, rendered from committed JSON that the
measuring command wrote. A table sits between `<!-- NAME:begin -->` and `<!-- NAME:end -->`;
NAME picks its renderer:

    shielded-table   assets/policies/<task>-shielded/eval{,_filter}.json   (tools/ship_shielded.sh)
    python-bench     docs/results/python-bench*.json                      (make python-bench)
    fidelity-pointwise     docs/results/fidelity.json                     (deepsafempc fidelity --ensemble --json)
    bench-rapier           docs/results/bench.json        (deepsafempc bench --repeat 5 --json)
    bench-mujoco           docs/results/bench-mujoco.json (deepsafempc bench --compare-mujoco --repeat 5 --json, --features mujoco)
    bench-mujoco-ratios    the same file: Rapier's steps/s over MuJoCo's per task
    bench-mpc              docs/results/bench-mpc.json    (deepsafempc bench-mpc --train-rows 0 --move-blocking 1,2,7 --json)
    bench-train            docs/results/bench-train{,-shield}.json  (deepsafempc bench-train [--shield] --iterations 3 --json)
    bench-train-backends   docs/results/bench-train-backends/{rapier,rapier-shield,mujoco}.json (the same, one sitting, + --backend mujoco)
    speed-before-after     docs/results/speed/train-wall-clock.json  (tools/speed_before_after.py)
    speed-bench-train      docs/results/speed/bench-train{,-shield}-{before,after}.json (the same sitting)
    speed-{before-after,bench-train,bench-step}-physics   the same under docs/results/speed/physics
                           (the kinematics rewrite; bench-step: bench-{before,after}.json)
    speed-{before-after,bench-train}-rollout   the same under docs/results/speed/rollout
                           (the per-env rollout and the predictor's fast tanh)
    speed-{before-after,bench-step}-layout   the same under docs/results/speed/layout
                           (compact body Jacobians and one placement per geom)
    warm-refits            docs/results/speed/warm-refits.json  (tools/warm_refits.py)
    move-blocking          docs/results/move-blocking/summary.json (tools/move_blocking_tuning.py)
    speed-mpc-condensing   docs/results/speed/mpc-condensing/<task>-{before,after}-<i>.json (the same,
                           for the adjoint condensing)
    speed-mpc-vjp          docs/results/speed/mpc-vjp/<task>-{before,after}-<i>.json (the same, for the
                           rows by vector–Jacobian products)
    speed-mpc-qp-share     docs/results/speed/mpc-qp-share/<task>-<i>.json (bench-mpc --task T --horizons
                           1,10 --train-rows 0 --json, i = 1…3): the steps' time in their QPs
    speed-shield-overhead  docs/results/speed/shield-overhead.json (tools/shield_overhead.py runs BIN)
    speed-shield-overhead-tuning  docs/results/speed/shield-overhead-tuning.json
                           (tools/shield_overhead.py sweep out/sweeps/protocol-tuning)
    speed-mpc-before-after docs/results/speed/mpc/<task>-{before,after}-<i>.json (bench-mpc --task T
                           --horizons 10 --train-rows 0 --json, the two builds in turn, i = 1…5)
    safe-return            docs/src/results/safe-return/report.json   (report docs/results/sweeps/safe-return)
    safe-return-pairs      the same: every pair's probabilities of improvement
    safe-return-summary    the same, with only the shielded method's pairs (the README)
    lag-tuning             docs/src/results/lag-tuning/report.json       (report … --out docs/src/results/lag-tuning)
    shield-ablation        docs/src/results/shield-ablation/report.json  (report … --out docs/src/results/shield-ablation)
    credited-action        docs/src/results/credited-action/report.json  (report … --out docs/src/results/credited-action)
    suite-table            docs/src/results/{protocol,protocol-shielded,suite}/report.json (tools/suite_table.py)
    protocol               docs/src/results/protocol/report.json         (report docs/results/sweeps/protocol --out docs/src/results/protocol)
    protocol-final{,-full,-pairs}  docs/src/results/protocol-final/report.json (report docs/results/sweeps/protocol
                           docs/results/sweeps/protocol-shielded --out docs/src/results/protocol-final;
                           tools/protocol_table.py): each method as deployed, and the shielded one's
                           probabilities of improvement
    sweep-headline         docs/src/results/sweep-headline/report.json   (report … --out docs/src/results/sweep-headline)
    training-filter-proxy  docs/results/training-filter-proxy/*.json        (tools/training_filter_proxy.sh)
    economic-filter-tuning docs/results/economic-filter-tuning/*.json       (tools/economic_filter_tuning.sh)
    episode-guarantee      docs/results/episode-guarantee/*.json            (tools/episode_guarantee.sh)
    swimmer-filter         docs/results/swimmer-filter/*.json               (tools/swimmer_filter_study.sh)
    predictor-fit-study    docs/results/predictor-fit/*.json                (tools/predictor_fit_study.py)
    predictor-yaw          docs/results/predictor-yaw/*.json                (tools/predictor_yaw_study.py)
    deployment-predictor   docs/results/deployment-predictor/protocol-tuning-choice.json
                           (tools/deployment_predictor_study.py run / choose)
    deployment-predictor-shipped  docs/results/deployment-predictor/shipped/*.json
                           (tools/shipped_predictor_check.sh)
    qp-tolerance           docs/results/qp-tolerance/*.json                 (tools/qp_tolerance_tuning.sh)
    tasks, mpc-table, mpc-table-mujoco, filter-comparison, mpc-targets, predictor-table,
    shield-training        see tools/eval_tables.py
    learning-results, transfer   see tools/learning_tables.py
    fidelity-ensembles, crosscheck-live, crosscheck-states, crosscheck-runs, crosscheck-fresh,
    crosscheck-fresh-before-after, soak
                           see tools/validation_tables.py
    shield-on-mamujoco     docs/results/shield-on-mamujoco.json          (make python-shield-on-mamujoco)
    mamujoco-side-by-side  docs/results/mamujoco-side-by-side*.json,
                     mujoco317-replay-of-*.json                           (make python-side-by-side)

    A figure in a sentence is `<!--v FILE#POINTER FORMAT-->1.22<!--/v-->`: the value at the JSON
    pointer in FILE, formatted (`.2f`, `,.0f`; a list joined by ", "; `#P÷Q` a ratio in percent;
    `#1−P` one minus the value).

    tools/tables.py --write FILE...   re-render every marked table in the files
    tools/tables.py --check FILE...   exit 1 if a marked table differs from its JSON (CI)
"""
import glob
import json
import os
import re
import statistics
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import eval_tables  # noqa: E402
import learning_tables  # noqa: E402
import measured  # noqa: E402
import report_table  # noqa: E402
import suite_table  # noqa: E402
import protocol_table  # noqa: E402
import shielded_table  # noqa: E402
import validation_tables  # noqa: E402

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def python_bench():
    rows = [
        "| task | deepsafempc `vector_env` (64 envs) | deepsafempc `parallel_env` | MaMuJoCo `parallel_env` | vector / MaMuJoCo | parallel / MaMuJoCo | MuJoCo's `mj_step` alone, MaMuJoCo's model | 10× / 3× MaMuJoCo as multiples of `mj_step` (per core / one core) | MaMuJoCo stack | machine |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for path in sorted(glob.glob(os.path.join(ROOT, "docs", "results", "python-bench*.json"))):
        with open(path) as f:
            b = json.load(f)
        mj = b.get("mamujoco_parallel_env")
        raw = b.get("mujoco_raw_step")
        rows.append(
            f"| {b['task']} | {b['deepsafempc_vector_env']:,.0f} | {b['deepsafempc_parallel_env']:,.0f} | "
            + (f"{mj:,.0f} | {b['vector_speedup']:.1f}× | {b['parallel_speedup']:.1f}× | "
               if mj else "not installed | – | – | ")
            + (f"{raw:,.0f} | {b['vector_10x_in_mujoco_steps_per_core']:.2f} / {b['parallel_3x_in_mujoco_steps']:.2f} | "
               if raw else "– | – | ")
            + (f"{b['mamujoco_versions']} |" if mj else "– |")
            + f" {b['machine']}, Python {b['python']} |"
        )
    return "\n".join(rows)


def fidelity_pointwise():
    with open(os.path.join(ROOT, "docs", "results", "fidelity.json")) as f:
        r = json.load(f)
    rows = [
        "| task | zero: 20 / 100 steps | sine: 20 / 100 | random: 20 / 100 | other figures: ours vs MuJoCo 3.17 (error) |",
        "|---|---|---|---|---|",
    ]
    for t in r["tasks"]:
        ms = {m["name"]: m for m in t["trajectories"]}
        cells = []
        for kind in ("zero", "sine", "random"):
            pair = [ms.get(f"{kind}: max |qpos err|, steps 1-{n}") for n in (20, 100)]
            cells.append(" / ".join(("–" if m is None else f"{m['error']:.1e}" if m["pass"] else f"**{m['error']:.1e}**")
                                    for m in pair))
        other = [m for n, m in ms.items() if "max |qpos err|" not in n]
        miss = lambda m: "" if m["pass"] else f", **over its {m['target']:g} target**"
        text = "; ".join(f"{m['name']}: {m['ours']:.6g} vs {m['mujoco']:.6g} ({m['error']:.2g}{miss(m)})" for m in other)
        rows.append(f"| {t['task']} | {' | '.join(cells)} | {text} |")
    return "\n".join(rows)


def _timing_table(name, key, columns, row):
    """A table of one timing command's JSON (`docs/results/NAME.json`): one row per entry of
    `key`, captioned with the machine and command that wrote it."""
    with open(os.path.join(ROOT, "docs", "results", f"{name}.json")) as f:
        r = json.load(f)
    rows = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    rows += [row(t) for t in r[key]]
    return "\n".join(rows) + _measured(r)


def bench_rapier(name="bench"):
    return _timing_table(
        name, "tasks",
        ["task", "backend", "1 env: best (median) steps/s", "vector env: best (median) steps/s", "envs / threads", "runs"],
        lambda t: f"| {t['task']} | {t['backend']} | {t['single_env_steps_per_s']:,.0f} ({t['single_env_median']:,.0f}) | "
        f"{t['vector_env_steps_per_s']:,.0f} ({t['vector_env_median']:,.0f}) | {t['envs']} / {t['threads']} | {t['repeats']} |")


def bench_mujoco_ratios():
    """Rapier's steps/s as a multiple of MuJoCo's, per task, from the same `--compare-mujoco` run."""
    r = measured.load("docs/results/bench-mujoco.json", "deepsafempc bench --compare-mujoco --repeat 5 --json")
    by = {(t["task"], t["backend"]): t for t in r["tasks"]}
    rows = ["| task | 1 env: best / median | vector env: best / median |", "|---|---|---|"]
    for task in dict.fromkeys(t["task"] for t in r["tasks"]):
        ra, mj = by.get((task, "rapier")), by.get((task, "mujoco"))
        if ra and mj:
            q = lambda k: ra[k] / mj[k]
            rows.append(f"| {task} | {q('single_env_steps_per_s'):.2f}× / {q('single_env_median'):.2f}× | "
                        f"{q('vector_env_steps_per_s'):.2f}× / {q('vector_env_median'):.2f}× |")
    return "\n".join(rows)


def _measured(r):
    return measured.caption(r)


def bench_mpc():
    return _timing_table(
        "bench-mpc", "mpc",
        ["task", "T", "solver", "steps (episodes)", "median ms", "p99 ms", "max ms", "SQP iterations",
         "IP iterations per QP", "fallbacks", "episode cost"],
        # Files before the bench ran episodes until its step count hold one episode each.
        lambda m: f"| {m['task']} | {m['horizon']} | {m['solver']} | {m['steps']} ({m.get('episodes', 1)}) | "
        f"{m['median_ms']:.3f} | "
        f"{m['p99_ms']:.3f} | {m['max_ms']:.3f} | {m['mean_iterations']:.2f} | {m['mean_qp_iterations']:.1f} | "
        f"{m['fallbacks']} | {m['episode_cost']:.0f} |")


def bench_train(files=(("bench-train.json", "plain", False), ("bench-train-shield.json", "`--shield`", True))):
    """`bench-train --json` files (under docs/results): (file, label, whether it is a `--shield`
    run), one row per task and file."""
    runs = []
    for name, label, shielded in files:
        runs.append((label, shielded, measured.load(f"docs/results/{name}", "deepsafempc bench-train --json (make results)")))
    # bench-train records the rows of the refit it times since it times one on the full buffer
    # D; earlier files timed the warm-up fit on the first iteration's 10k rows.
    full = [row.get("refit_rows") for _, shielded, r in runs if shielded for row in r["rows"]]
    what = (f"refit s ({full[0]:,} rows)", "with that refit amortised (1 per 10 iterations)") if full and all(full) else (
        "warm-up fit s (10k rows)", "with the warm-up fit amortised (1 per 10 iterations)")
    rows = [
        f"| task | training | env steps/s (timed iterations) | {what[1]} | physics | inference | learning | shield | {what[0]} |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    by_task = {}
    for label, shielded, r in runs:
        for row in r["rows"]:
            by_task.setdefault(row["task"], []).append((label, shielded, row))
    pct = lambda x: f"{100 * x:.0f} %"
    for task, entries in by_task.items():
        for label, shielded, t in entries:
            # Plain runs have no refit and no shield: their columns are dashes.
            amortised, shield, fit = (
                (f"{t['env_steps_per_s_with_refits']:,.0f}", pct(t["filter"]), f"{t['refit_seconds']:.2f}")
                if shielded else ("–", "–", "–"))
            rows.append(
                f"| {task} | {label} | {t['env_steps_per_s']:,.0f} | {amortised} | "
                f"{pct(t['physics'])} | {pct(t['inference'])} | {pct(t['learning'])} | {shield} | {fit} |"
            )
    return "\n".join(rows) + measured.captions([r for _, _, r in runs])


def bench_train_backends():
    """Rapier (plain and `--shield`) and the MuJoCo backend measured one after the other on one
    machine (`make bench-train-backends`), so that the backends can be compared."""
    return bench_train((("bench-train-backends/rapier.json", "plain, Rapier", False),
                        ("bench-train-backends/rapier-shield.json", "`--shield`, Rapier", True),
                        ("bench-train-backends/mujoco.json", "plain, MuJoCo backend", False)))


def speed_before_after(folder="speed"):
    """The wall clock of real `train` runs at two revisions, alternating on one machine
    (`tools/speed_before_after.py`): env steps/s before and after, their ratio, and the shielded
    run's share of the plain one at each revision."""
    r = measured.load(f"docs/results/{folder}/train-wall-clock.json", "tools/speed_before_after.py")
    plain = {(x["task"], x["env_steps"]): x for x in r["runs"] if not x["shield"]}
    rows = [f"| task | training | env steps | env steps/s at {r['before_rev']} | env steps/s at {r['after_rev']} | after / before | shielded / plain at {r['before_rev']} | shielded / plain at {r['after_rev']} | same last-iteration return |",
            "|---|---|---|---|---|---|---|---|---|"]
    for x in r["runs"]:
        b, a = x["before"]["env_steps_per_s"], x["after"]["env_steps_per_s"]
        share = ("–", "–")
        p = plain.get((x["task"], x["env_steps"]))
        if x["shield"] and p:
            share = (f"{b / p['before']['env_steps_per_s']:.2f}", f"{a / p['after']['env_steps_per_s']:.2f}")
        label = "`--shield`" if x["shield"] else "plain"
        same = "yes" if x["before"]["last_return"] == x["after"]["last_return"] else "no"
        rows.append(f"| {x['task']} | {label} | {x['env_steps']:,} | {b:,.0f} | {a:,.0f} | {a / b:.2f} | {share[0]} | {share[1]} | {same} |")
    return "\n".join(rows) + measured.caption(r)


def speed_bench_train(folder="speed"):
    """`bench-train` (plain and `--shield`) of both revisions of the same sitting."""
    r = measured.load(f"docs/results/{folder}/train-wall-clock.json", "tools/speed_before_after.py")
    files = []
    for label, rev in (("before", r["before_rev"]), ("after", r["after_rev"])):
        files += [(f"{folder}/bench-train-{label}.json", f"plain, {rev}", False),
                  (f"{folder}/bench-train-shield-{label}.json", f"`--shield`, {rev}", True)]
    return bench_train(tuple(files))


def speed_bench_step(folder):
    """`bench --envs 1 --repeat 3` of both revisions, alternating rounds of one sitting: one
    env's control steps/s (best and median over the rounds) and their ratio."""
    r = measured.load(f"docs/results/{folder}/train-wall-clock.json", "tools/speed_before_after.py")
    runs = {label: measured.load(f"docs/results/{folder}/bench-{label}.json", "tools/speed_before_after.py")
            for label in ("before", "after")}
    rows = [f"| task | 1 env at {r['before_rev']}: best (median) steps/s | at {r['after_rev']} | after / before (best, median) |",
            "|---|---|---|---|"]

    def merged(run):
        """Per task over the alternating rounds: the best of the bests, the median of the medians."""
        out = {}
        for rnd in run["rounds"]:
            for t in rnd["tasks"]:
                out.setdefault(t["task"], []).append(t)
        return {task: {"task": task, "single_env_steps_per_s": max(x["single_env_steps_per_s"] for x in ts),
                       "single_env_median": statistics.median(x["single_env_median"] for x in ts)}
                for task, ts in out.items()}
    after = merged(runs["after"])
    for b in merged(runs["before"]).values():
        a = after.get(b["task"])
        if a:
            rows.append(f"| {b['task']} | {b['single_env_steps_per_s']:,.0f} ({b['single_env_median']:,.0f}) | "
                        f"{a['single_env_steps_per_s']:,.0f} ({a['single_env_median']:,.0f}) | "
                        f"{a['single_env_steps_per_s'] / b['single_env_steps_per_s']:.2f} / "
                        f"{a['single_env_median'] / b['single_env_median']:.2f} |")
    rounds = len(runs["after"]["rounds"])
    return "\n".join(rows) + f"\n\n{rounds} rounds, the binaries alternating." + measured.caption(runs["after"])


def warm_refits():
    """Refits from scratch against warm-started ones (`tools/warm_refits.py`): the predictor's
    validation velocity error after the refits, the last iteration's return and cost, and the
    training episodes' summed cost."""
    r = measured.load("docs/results/speed/warm-refits.json", "tools/warm_refits.py")
    rows = ["| task | env steps | refits | validation velocity RMSE after refits 2–4 (m/s) | after the last three | last return | last cost | Σ training-episode cost |",
            "|---|---|---|---|---|---|---|---|"]
    for x in r["runs"]:
        kind = f"warm, {x['warm_refit_epochs']} epochs" if x["warm_refit_epochs"] else f"from scratch, {x['refit_epochs']} epochs"
        e = x["val_velocity_rmse_after_each_refit"]
        fmt = lambda v: " / ".join(f"{y:.3f}" for y in v)
        rows.append(f"| {x['task']} | {x['env_steps']:,} | {kind} | {fmt(e[1:4])} | {fmt(e[-3:])} | "
                    f"{x['last_return']:,.1f} | {x['last_cost']:.1f} | {x['training_cost_sum']:,.0f} |")
    return "\n".join(rows) + f"\n\nFrom the runs' `run.json` and `metrics.jsonl`, by `{r['command']}`."


def _cell(i, digits=1):
    if i["low"] == i["high"]:
        return f"{i['estimate']:.{digits}f}"
    return f"{i['estimate']:.{digits}f} [{i['low']:.{digits}f}, {i['high']:.{digits}f}]"


def _method_name(m):
    if m.startswith("mappo-pidlag"):
        return f"PID-Lagrangian MAPPO (limit {m[len('mappo-pidlag'):]})"
    if m.startswith("mappo-lag"):
        return f"MAPPO-Lagrangian (limit {m[len('mappo-lag'):]})"
    if m.startswith("mappo-shielded"):
        method, _, deployment = m.partition(" + ")
        horizon = re.search(r"-horizon=(\d+)", method)
        margin = re.search(r"-margin_fraction=([0-9.]+)", method)
        # The Ant's arms differ in the training filter's horizon and margin: name both.
        name = f"trained through a T = {horizon.group(1)} shield" if horizon else "trained through the shield"
        if horizon and margin:
            name += f" (margin {margin.group(1)})"
        if not deployment:
            return name + ", no filter"
        beta = re.search(r"-reward_weight=([0-9.]+)", deployment)
        if "optimise_safe_plans=true" in deployment and beta:
            return name + f" + economic deployment filter (β {beta.group(1)})"
        return name + " + deployment filter"
    return "MAPPO" + (" + deployment filter" if " + filter" in m else "")


def _flipped(i):
    """P(B better than A) from the report's P(A better than B): ties count one half, so the
    estimate is the complement, and the percentile interval of the complements (the same
    bootstrap resamples, linear-interpolation quantiles) is [1 − high, 1 − low]."""
    return {"estimate": 1 - i["estimate"], "low": 1 - i["high"], "high": 1 - i["low"]}


def _safe_return_report():
    with open(os.path.join(ROOT, "docs", "src", "results", "safe-return", "report.json")) as f:
        return json.load(f)


def _safe_return_groups(groups):
    """The safe-return groups table: one row per (task, method)."""
    rows = [
        "| task | method | env steps | seeds | return: IQM [95 % CI] | cost: mean [95 % CI] | training-episode cost (run mean) |",
        "|---|---|---|---|---|---|---|",
    ]
    for g in groups:
        rows.append(
            f"| {g['task']} | {_method_name(g['method'])} | {g['steps']:.0e} | {len(g['seeds'])} | "
            f"{_cell(g['episode_return']['iqm'])} | {_cell(g['episode_cost']['mean'])} | {_cell(g['training_cost']['mean'])} |"
        )
    return rows


def safe_return_summary():
    """The README's cut of the safe-return sweep: MAPPO-Lagrangian, the paper's recipe (MAPPO +
    deployment filter) and each shielded arm with its deployment filter; then each such arm
    against each MAPPO-Lagrangian, the shielded arm first (the book has every group and pair)."""
    r = _safe_return_report()
    shielded = lambda m: m.startswith("mappo-shielded") and " + filter" in m  # noqa: E731
    kept = lambda m: m.startswith(("mappo-lag", "mappo-pidlag", "mappo + filter")) or shielded(m)  # noqa: E731
    rows = _safe_return_groups(g for g in r["groups"] if kept(g["method"]))
    rows += ["", "| task | trained through the shield, deployed with a filter | against | P(higher return) | P(lower cost) |",
             "|---|---|---|---|---|"]
    for p in r["improvements"]:
        a, b = p["a"], p["b"]
        if shielded(a) and b.startswith(("mappo-lag", "mappo-pidlag")):
            ret, cost = p["higher_return"], p["lower_cost"]
        elif shielded(b) and a.startswith(("mappo-lag", "mappo-pidlag")):
            (a, b), ret, cost = (b, a), _flipped(p["higher_return"]), _flipped(p["lower_cost"])
        else:
            continue
        rows.append(
            f"| {p['task']} | {_method_name(a).replace('trained through ', '')} | {_method_name(b)} | "
            f"{_cell(ret, 2)} | {_cell(cost, 2)} |"
        )
    return "\n".join(rows)


def safe_return():
    """The safe-return sweep's report (`report docs/results/sweeps/safe-return --out
    docs/src/results/safe-return`): one row per (task, method), finished jobs only."""
    return "\n".join(_safe_return_groups(_safe_return_report()["groups"]))


def safe_return_pairs():
    """The same report's probabilities of improvement, every pair of methods of a task (the
    book's appendix)."""
    r = _safe_return_report()
    rows = ["| task | A | B | P(return A > B) | P(cost A < B) |", "|---|---|---|---|---|"]
    for p in r["improvements"]:
        rows.append(
            f"| {p['task']} | {_method_name(p['a'])} | {_method_name(p['b'])} | "
            f"{_cell(p['higher_return'], 2)} | {_cell(p['lower_cost'], 2)} |"
        )
    return "\n".join(rows)


def training_filter_proxy():
    """`tools/training_filter_proxy.sh`: the shipped shielded Ant, sampled, under candidate training
    filters; one row per `docs/results/training-filter-proxy/ant-h<T>-m<margin>.json`."""
    rows = [
        "| horizon T | margin kept | episodes | return | cost per episode | cost per 1,000 steps | episodes ended early | mean velocity | steps the filter changed | filter median ms |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    files = glob.glob(os.path.join(ROOT, "docs", "results", "training-filter-proxy", "ant-h*-m*.json"))
    runs = [measured.load(f, "tools/training_filter_proxy.sh") for f in files]
    runs.sort(key=lambda r: (r["mpc"]["horizon"], r["mpc"]["margin_fraction"]))
    for r in runs:
        eps, m = r["episodes"], r["mpc"]
        steps = sum(e["length"] for e in eps)
        per_1000 = 1000 * sum(e["cost"] for e in eps) / steps
        early = sum(e["length"] < 1000 for e in eps)
        rows.append(
            f"| {m['horizon']} | {m['margin_fraction']:g} | {len(eps)} | {r['mean_return']:.0f} ± {r['std_return']:.0f} | "
            f"{r['mean_cost']:.1f} ± {r['std_cost']:.1f} | {per_1000:.1f} | {early} | {r['mean_velocity']:.3f} | "
            f"{m['intervention_rate']:.3f} | {m['median_ms']:.3f} |")
    return "\n".join(rows) + measured.rows_caption(runs, script="tools/training_filter_proxy.sh")


# The robots as the tuning files name them (the task id's first word), in the book's order.
ROBOT_ORDER = ["halfcheetah", "ant", "swimmer"]
ROBOT_NAMES = {"halfcheetah": "HalfCheetah 2x3", "ant": "Ant 2x4", "swimmer": "Swimmer 2x1"}
# The paper's partition of each robot (the suite has other partitions with other thresholds).
PAPER_TASK = {"halfcheetah": "halfcheetah-2x3", "ant": "ant-2x4", "swimmer": "swimmer-2x1"}


def economic_filter_tuning():
    """`tools/economic_filter_tuning.sh`: the shipped shielded policies under the economic
    deployment filter, a row per task and β, each tuning reset-seed set a pair of columns."""
    files = sorted(glob.glob(os.path.join(ROOT, "docs", "results", "economic-filter-tuning", "*-beta*-seed*.json")))
    found = {}
    for f in files:
        robot, beta, seed = re.match(r"(\w+)-beta(.+)-seed(\d+)\.json", os.path.basename(f)).groups()
        found[(robot, float(beta), int(seed))] = measured.load(f, "tools/economic_filter_tuning.sh")
    seeds = sorted({s for _, _, s in found})
    head = ["task", "β"] + [f"reset seeds {s}+: return / cost / velocity / action change" for s in seeds]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for robot, beta in sorted({(r, b) for r, b, _ in found}, key=lambda k: (ROBOT_ORDER.index(k[0]), k[1])):
        cells = []
        for seed in seeds:
            r = found.get((robot, beta, seed))
            cells.append("–" if r is None else
                         f"{r['mean_return']:.1f} ± {r['std_return']:.1f} / {r['mean_cost']:.1f} / "
                         f"{r['mean_velocity']:.3f} / {r['mpc']['mean_action_change']:.3f}")
        rows.append(f"| {ROBOT_NAMES[robot]} | {beta:g} | " + " | ".join(cells) + " |")
    return "\n".join(rows) + measured.rows_caption(list(found.values()), "evaluations", script="tools/economic_filter_tuning.sh")


TASK_NAMES = {"halfcheetah-2x3": "HalfCheetah 2x3", "swimmer-2x1": "Swimmer 2x1", "ant-2x4": "Ant 2x4"}


def deployment_predictor():
    """`tools/deployment_predictor_study.py choose`: per tuning configuration and deployment
    filter, the online predictor against the data loop's, pooled over the tuning seeds."""
    path = os.path.join("docs", "results", "deployment-predictor", "protocol-tuning-choice.json")
    choice = measured.load(path, "tools/deployment_predictor_study.py choose docs/results/deployment-predictor/protocol-tuning")

    def config(m):
        parts = [f"β {m['correction_penalty']:g}"]
        parts += [f"{k.replace('_', ' ')} {'off' if v is None else v}" for k, v in sorted(m.get("filter", {}).items())]
        if m.get("warm_refit_epochs") is not None:
            parts.append(f"warm refits ({m['warm_refit_epochs']} epochs)")
        return ", ".join(parts)

    def key(k):
        if k is None:
            return "–"
        feasible, over, ret = k
        return f"{ret:.1f}" + ("" if feasible else f" ({-over} over 25)")

    def grid(c):
        # The grid's overrides of the run's settings (the Swimmer's second round).
        shield = c.get("shield", {})
        parts = [f"refits every {shield['refit_every']}"] if "refit_every" in shield else []
        if "credited_action" in shield:
            parts.append(f"credits the {shield['credited_action']} action")
        return "".join(f", {x}" for x in parts)

    rows = ["| task | training configuration | deployment filter | online predictor: mean return | data loop's: mean return | deployed with |",
            "|---|---|---|---|---|---|"]
    for p in choice["picks"]:
        rows.append(f"| {p['task']} | {config(p['method'])}{grid(p.get('config', {}))} | `{p['filter']}` | {key(p['online'])} | "
                    f"{key(p['data_loop'])} | {'the data loop' if p['pick'] == 'data_loop' else 'online'} |")
    return ("\n".join(rows) + "\n\nMean return over the tuning seeds' evaluation episodes (30: seeds 100–102, "
            "reset seeds 20000–20009 each), with the episodes over 25 where there are any; both "
            "predictors evaluated by the same build. Rule: " + choice["rule"] + ".")


def deployment_predictor_shipped():
    """`tools/shipped_predictor_check.sh`: the shipped shielded policies with their online
    predictor and with the data loop's, on the tuning reset seeds."""
    script = "tools/shipped_predictor_check.sh"
    base = os.path.join("docs", "results", "deployment-predictor", "shipped")
    rows = ["| task | online predictor: return / cost (episodes over 25, costliest) | the data loop's |",
            "|---|---|---|"]
    records = []
    for robot in ROBOT_ORDER:
        task = PAPER_TASK[robot]
        cells = []
        for which in ("online", "data-loop"):
            r = measured.load(os.path.join(base, f"{task}-{which}.json"), script)
            records.append(r)
            costs = [e["cost"] for e in r["episodes"]]
            cells.append(f"{r['mean_return']:.1f} / {r['mean_cost']:.1f} ({sum(c > 25 for c in costs)}, {max(costs):g})")
        rows.append(f"| {ROBOT_NAMES[robot]} | " + " | ".join(cells) + " |")
    return ("\n".join(rows) + "\n\n10 deterministic episodes on reset seeds 20000–20009, each policy's "
            "shipped deployment filter, no time budget."
            + measured.rows_caption(records, "evaluations", script=script))


def swimmer_filter():
    """`tools/swimmer_filter_study.sh`: the Swimmer's deployment filter on policies trained
    without it and with it, planning on the learned predictor and on the simulator, by horizon."""
    script = "tools/swimmer_filter_study.sh"
    base = os.path.join("docs", "results", "swimmer-filter")
    index = measured.load(os.path.join(base, "index.json"), script)
    names = {"lagrangian": "MAPPO-Lagrangian (protocol, seed 4)",
             "pid-lagrangian": "PID-Lagrangian MAPPO (protocol, seed 4)",
             "shielded": "trained through the shield (shipped)"}
    horizons = sorted({r["horizon"] for r in index["runs"]})
    head = ["policy", "alone"] + [f"{d} model, T = {h}" for d in ("learned", "simulator") for h in horizons]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    records = []

    def cell(r):
        records.append(r)
        costs = [e["cost"] for e in r["episodes"]]
        over = sum(c > 25 for c in costs)
        return f"{r['mean_return']:.1f} / {r['mean_cost']:.1f} ({over} over 25)"

    for policy in ("lagrangian", "pid-lagrangian", "shielded"):
        cells = [cell(measured.load(os.path.join(base, f"{policy}-off.json"), script))]
        for dynamics in ("learned", "simulator"):
            for h in horizons:
                run = next(r for r in index["runs"] if (r["policy"], r["dynamics"], r["horizon"]) == (policy, dynamics, h))
                cells.append(cell(measured.load(os.path.join(base, run["file"]), script)))
        rows.append(f"| {names[policy]} | " + " | ".join(cells) + " |")
    return ("\n".join(rows) + "\n\nCells: mean return / mean cost over 10 deterministic episodes (reset seeds "
            "20000–20009), and how many episodes cost more than 25."
            + measured.rows_caption(records, "evaluations", script=script))


def predictor_fit():
    """`tools/predictor_fit_study.py`: the predictor's velocity error on another run's buffer D, by
    the action its rows hold, Adam's first step size and the epoch budget."""
    script = "tools/predictor_fit_study.py"
    base = os.path.join("docs", "results", "predictor-fit")
    index = measured.load(os.path.join(base, "index.json"), script)
    arms = sorted({(r["actions"], r["lr"]) for r in index["runs"]}, key=lambda a: (a[0] != "raw", a[1]))
    budgets = sorted({r["epochs"] for r in index["runs"]})
    names = {"raw": "as recorded", "applied": "as applied"}
    head = ["task", "epochs"] + [f"actions {names[a]}, lr {lr:g}" for a, lr in arms]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    records = []
    for task in dict.fromkeys(r["task"] for r in index["runs"]):
        for epochs in budgets:
            cells = []
            for actions, lr in arms:
                run = next(r for r in index["runs"]
                           if (r["task"], r["actions"], r["lr"], r["epochs"]) == (task, actions, lr, epochs))
                rec = measured.load(os.path.join(base, run["file"]), script)
                records.append(rec)
                cells.append(f"{rec['fit']['best']['val_velocity_rmse']:.4f} / {rec['velocity_rmse']:.4f}")
            rows.append(f"| {task} | {epochs} | " + " | ".join(cells) + " |")
    return ("\n".join(rows) + "\n\nCells: one-step velocity RMSE in m/s of a predictor trained on the "
            "buffer D of one tuning run (seed 100): on its held-out validation blocks (the same run), "
            "and on every row of another run (seed 101, actions as applied)."
            + measured.rows_caption(records, "evaluations", script=script))


def predictor_yaw():
    """`tools/predictor_yaw_study.py`: the Swimmer's predictor fitted on one run's buffer D with and
    without yaw-turned copies of its rows, scored on every other tuning run's buffer D."""
    script = "tools/predictor_yaw_study.py"
    base = os.path.join("docs", "results", "predictor-yaw")
    index = measured.load(os.path.join(base, "index.json"), script)
    copies = index["copies"]
    head = ["fitted on (seed)", "yaw copies", "own held-out blocks", "other runs: median",
            "other runs: best / worst", "other runs: median 99 % quantile of the error",
            f"other runs where {copies} copies are better"]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    records = {}
    for run in index["runs"]:
        records[(run["seed"], run["yaw_copies"])] = measured.load(os.path.join(base, run["file"]), script)

    def median(values):
        v = sorted(values)
        return 0.5 * (v[(len(v) - 1) // 2] + v[len(v) // 2])

    for seed in sorted({s for s, _ in records}):
        plain, turned = records[(seed, 0)], records[(seed, copies)]
        for rec in (plain, turned):
            rmse = [s["velocity_rmse"] for s in rec["scores"].values()]
            q99 = [dict((round(l, 6), q) for l, q in s["cost_velocity_error"]["quantiles"])[0.99]
                   for s in rec["scores"].values()]
            better = ""
            if rec is turned:
                wins = sum(turned["scores"][j]["velocity_rmse"] < plain["scores"][j]["velocity_rmse"]
                           for j in turned["scores"])
                better = f"{wins} of {len(turned['scores'])}"
            rows.append(f"| {seed} | {rec['yaw_copies']} | {rec['fit']['best']['val_velocity_rmse']:.4f} "
                        f"| {median(rmse):.4f} | {min(rmse):.4f} / {max(rmse):.4f} | {median(q99):.4f} | {better} |")
    headings = [h["mean_heading"] for h in index["held_out"]]
    return ("\n".join(rows) + "\n\nCells: one-step velocity error (RMSE, m/s) of a Swimmer predictor fitted "
            "on the buffer D of one tuning run (β 0.05, proposed action credited, refits every 2 "
            "iterations), on its own held-out blocks and on the buffer D of each of the "
            f"{len(index['held_out']) - 1} other finished Swimmer tuning runs, whose rows' mean headings "
            f"range from {min(headings):+.2f} to {max(headings):+.2f} rad."
            + measured.rows_caption(list(records.values()), "fits", script=script))


def episode_guarantee():
    """`tools/episode_guarantee.sh`: the shipped shielded policies' deployment filters without and
    with `episode_guarantee`, a row per task and level, each reset-seed set a column."""
    script = "tools/episode_guarantee.sh"
    base = os.path.join("docs", "results", "episode-guarantee")
    tasks = measured.load(os.path.join("docs", "results", "tasks.json"), "deepsafempc tasks --json")
    threshold = {robot: next(t["velocity_threshold"] for t in tasks["tasks"] if t["task"] == task)
                 for robot, task in PAPER_TASK.items()}
    seeds = [20000, 50000]
    head = ["task", "guarantee", "model error at the level (m/s, share of the threshold)"] + [
        f"reset seeds {s}–{s + 9} (tuning)" if s == 20000 else f"reset seeds {s}–{s + 9}" for s in seeds]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    records = []
    for robot in ROBOT_ORDER:
        cal = measured.load(os.path.join(base, f"{robot}-calibration.json"), script)
        records.append(cal)
        quantile = dict((round(l, 6), q) for l, q in cal["cost_velocity_error"]["quantiles"])
        for level in ["none", "0.99", "0.995"]:
            if level == "none":
                err = "–"
            else:
                q = quantile[round(float(level), 6)]
                err = f"{q:.4f} ({100 * q / threshold[robot]:.0f} %)"
            cells = []
            for seed in seeds:
                r = measured.load(os.path.join(base, f"{robot}-q{level}-seed{seed}.json"), script)
                if "refused" in r:
                    cells.append("refused (model error over 50 % of the threshold)"
                                 if "cannot guarantee" in r["refused"] else "refused")
                    continue
                records.append(r)
                costs = [e["cost"] for e in r["episodes"]]
                over = sum(c > 25 for c in costs)
                cells.append(f"{r['mean_return']:.1f} / {r['mean_cost']:.1f} / max {max(costs):g}"
                             + (f" ({over} over 25)" if over else ""))
            label = "off" if level == "none" else level
            rows.append(f"| {ROBOT_NAMES[robot]} | {label} | {err} | " + " | ".join(cells) + " |")
    return ("\n".join(rows) + "\n\nCells: mean return / mean cost / the costliest episode."
            + measured.rows_caption(records, "evaluations", script=script))


def qp_tolerance():
    """`tools/qp_tolerance_tuning.sh`: each shipped policy with its deployment filter at each of
    Clarabel's tolerances, a row per policy and tolerance."""
    files = sorted(glob.glob(os.path.join(ROOT, "docs", "results", "qp-tolerance", "*-tol*-seed*.json")))
    found = {}
    for f in files:
        policy, tol, seed = re.match(r"(.+)-tol(.+)-seed(\d+)\.json", os.path.basename(f)).groups()
        found[(policy, float(tol), int(seed))] = measured.load(f, "tools/qp_tolerance_tuning.sh")
    order = ["halfcheetah-2x3", "ant-2x4", "halfcheetah-2x3-shielded", "ant-2x4-shielded", "swimmer-2x1-shielded"]
    head = ["policy + its deployment filter", "qp_tolerance", "reset seeds", "return", "cost (costliest episode)",
            "interior-point iterations per QP", "episode length (min)"]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for policy, tol, seed in sorted(found, key=lambda k: (order.index(k[0]) if k[0] in order else 99, -k[1], k[2])):
        r = found[(policy, tol, seed)]
        costs = [e["cost"] for e in r["episodes"]]
        lengths = [e["length"] for e in r["episodes"]]
        rows.append(f"| `{policy}` | {tol:.0e} | {seed}–{seed + len(costs) - 1} | {r['mean_return']:.1f} ± {r['std_return']:.1f} | "
                    f"{r['mean_cost']:.1f} ({max(costs):g}) | {r['mpc']['mean_qp_iterations']:.2f} | "
                    f"{r['mean_length']:.0f} ({min(lengths)}) |")
    return "\n".join(rows) + measured.rows_caption(list(found.values()), "evaluations", script="tools/qp_tolerance_tuning.sh")


def move_blocking():
    """Move blocking at T = 10 on every shipped policy with its filter (tools/move_blocking_tuning.py):
    return, cost and the costliest episode per candidate pattern, and what the rule chose."""
    with open(os.path.join(ROOT, "docs", "results", "move-blocking", "summary.json")) as f:
        r = json.load(f)
    head = ["policy + its filter at T = 10", "move blocking", "return", "cost (costliest episode)",
            "episode length (min)", "interior-point iterations per QP"]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for x in r["rows"]:
        blocks = r["candidates"][x["blocking"]]
        name = "none" if not blocks else "[" + ", ".join(map(str, blocks)) + "]"
        rows.append(f"| `{x['policy']}` | {name} | {x['return']:.1f} ± {x['return_std']:.1f} | "
                    f"{x['cost']:.1f} ({x['costliest']:g}) | {x['min_length']} | {x['qp_iterations']:.2f} |")
    passing = ", ".join(r["passing"]) or "none"
    chosen = "no blocking" if r["chosen"] == "none" else r["chosen"]
    caption = measured.rows_caption([{"measured": x["measured"]} for x in r["rows"]], "evaluations",
                                    script="tools/move_blocking_tuning.py")
    return ("\n".join(rows) + f"\n\nReset seeds {r['seed']}–{r['seed'] + r['episodes'] - 1}. Candidates passing the rule: "
            f"{passing}; the default: {chosen}." + caption)


def speed_mpc_before_after(folder="mpc"):
    """The T = 10 RTI filter step of two builds run in turn (`bench-mpc --horizons 10`, files in
    docs/results/speed/<folder>): per task the per-step medians of each run and the ratio after /
    before pair by pair."""
    import statistics
    found = {}
    for f in glob.glob(os.path.join(ROOT, "docs", "results", "speed", folder, "*-*-*.json")):
        named = re.match(r"(.+)-(before|after)-(\d+)\.json", os.path.basename(f))
        if not named:  # the folder's other files (e.g. the episodes behind the text)
            continue
        task, role, i = named.groups()
        r = measured.load(f, "bench-mpc")
        found[(task, role, int(i))] = (r, [x for x in r["mpc"] if x["solver"] == "rti"][0])
    head = ["task", "pairs", "median ms per step, before (each run)", "after (each run)",
            "after / before, pair by pair: median [min, max]", "p99 ms, median run: before → after",
            "IP iterations per QP", "steps per run (the episode's, before / after)"]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    records = []
    for task in ["halfcheetah-2x3", "ant-2x4", "swimmer-2x1"]:
        pairs = sorted(i for (t, role, i) in found if t == task and role == "before" and (t, "after", i) in found)
        if not pairs:
            continue
        b = [found[(task, "before", i)][1] for i in pairs]
        a = [found[(task, "after", i)][1] for i in pairs]
        records += [found[(task, role, i)][0] for i in pairs for role in ("before", "after")]
        ratios = [y["median_ms"] / x["median_ms"] for x, y in zip(b, a)]
        ms = lambda rs: ", ".join(f"{r['median_ms']:.3f}" for r in rs)
        med = lambda rs, k: statistics.median(r[k] for r in rs)
        rows.append(f"| {task} | {len(pairs)} | {ms(b)} | {ms(a)} | {statistics.median(ratios):.2f} [{min(ratios):.2f}, {max(ratios):.2f}] | "
                    f"{med(b, 'p99_ms'):.3f} → {med(a, 'p99_ms'):.3f} | {med(b, 'mean_qp_iterations'):.1f} / {med(a, 'mean_qp_iterations'):.1f} | "
                    f"{b[0]['steps']} / {a[0]['steps']} |")
    return "\n".join(rows) + measured.rows_caption(records, "runs")


def speed_mpc_qp_share():
    """Where the filter's step goes (`bench-mpc --horizons 1,10`, files in
    docs/results/speed/mpc-qp-share): per task and configuration, each run's median step and the
    median step's time in its QPs, and the QPs' share of all the steps' time."""
    import statistics
    found = {}
    for f in glob.glob(os.path.join(ROOT, "docs", "results", "speed", "mpc-qp-share", "*-*.json")):
        named = re.match(r"(.+)-(\d+)\.json", os.path.basename(f))
        if named:
            found[(named.group(1), int(named.group(2)))] = measured.load(f, "bench-mpc")
    head = ["task", "T", "solver", "runs", "median ms per step (each run)", "the steps' QP time: median ms (each run)",
            "the QPs' share of the steps' time: median [min, max]", "QPs per step", "IP iterations per QP",
            "the step's target (T = 10 real-time iteration): the QPs' median alone"]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    records = []
    targets = {"halfcheetah-2x3": 0.5, "ant-2x4": 1.0}
    for task in ["halfcheetah-2x3", "ant-2x4", "swimmer-2x1"]:
        runs = [found[k] for k in sorted(k for k in found if k[0] == task)]
        records += runs
        if not runs:
            continue
        for r0 in runs[0]["mpc"]:
            same = [x for r in runs for x in r["mpc"] if (x["horizon"], x["solver"]) == (r0["horizon"], r0["solver"])]
            shares = [x["qp_share"] for x in same]
            each = lambda k: ", ".join(f"{x[k]:.3f}" for x in same)
            med = lambda k: statistics.median(x[k] for x in same)

            def verdict(task, r0, same):
                target = targets.get(task)
                if target is None or (r0["horizon"], r0["solver"]) != (10, "rti"):
                    return "–"
                above = sum(x["median_qp_ms"] > target for x in same)
                return f"≤ {target} ms: above it in {above} of {len(same)} runs"
            rows.append(f"| {task} | {r0['horizon']} | {r0['solver']} | {len(same)} | {each('median_ms')} | {each('median_qp_ms')} | "
                        f"{100 * statistics.median(shares):.0f} % [{100 * min(shares):.0f}, {100 * max(shares):.0f}] | "
                        f"{med('mean_iterations'):.2f} | {med('mean_qp_iterations'):.1f} | {verdict(task, r0, same)} |")
    return "\n".join(rows) + measured.rows_caption(records, "runs")


def speed_shield_overhead():
    """`train` plain, `--shield` and `--shield --warm-refit-epochs 3`, alternating (each run's
    env steps/s and the shielded arms' ratio to plain, round by round)."""
    import statistics
    r = measured.load("docs/results/speed/shield-overhead.json", "tools/shield_overhead.py runs BIN")
    head = ["task", "env steps", "rounds", "plain: env steps/s (each round)", "`--shield`", "`--shield --warm-refit-epochs 3`",
            "`--shield` / plain: median [min, max]", "warm refits / plain: median [min, max]"]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for task in dict.fromkeys(x["task"] for x in r["runs"]):
        arm = lambda a: sorted((x for x in r["runs"] if x["task"] == task and x["arm"] == a), key=lambda x: x["round"])
        plain, cold, warm = arm("plain"), arm("shield"), arm("shield-warm3")
        each = lambda xs: ", ".join(f"{x['env_steps_per_s']:,.0f}" for x in xs)

        def ratio(xs):
            q = [x["env_steps_per_s"] / p["env_steps_per_s"] for x, p in zip(xs, plain)]
            return f"{statistics.median(q):.2f} [{min(q):.2f}, {max(q):.2f}]"
        rows.append(f"| {task} | {plain[0]['env_steps']:,} | {len(plain)} | {each(plain)} | {each(cold)} | {each(warm)} | {ratio(cold)} | {ratio(warm)} |")
    return "\n".join(rows) + measured.rows_caption([r], "sitting")


def speed_shield_overhead_tuning():
    """The protocol's tuning runs (2e6 env steps, seeds 100–102): per task and training
    configuration, the seconds each run booked to the filter and the refits, and its wall clock
    without them as a share of its wall clock."""
    import statistics
    r = measured.load("docs/results/speed/shield-overhead-tuning.json", "tools/shield_overhead.py sweep out/sweeps/protocol-tuning")
    head = ["task", "training configuration", "refits", "seeds", "physics s per run (each seed)", "filter s per run (each seed)",
            "refits s per run (each seed)", "the run without filter and refits, as a share of its wall clock: median [min, max]",
            "the run without filter and refits, as a share of the run without refits (the filter's cost alone): median [min, max]"]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    groups = {}
    for j in r["jobs"]:
        m = dict(j["method"])
        warm = m.pop("warm_refit_epochs", None)
        m.pop("kind", None)
        key = (j["task"], json.dumps(m, sort_keys=True), warm, json.dumps(j.get("config", {}), sort_keys=True))
        groups.setdefault(key, []).append(j)
    for (task, method, warm, grid), js in sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][1], kv[0][2] or 0, kv[0][3])):
        js.sort(key=lambda j: j["seed"])
        m = json.loads(method)
        share = [(j["wall_seconds"] - j["filter"] - j["predictor"]) / j["wall_seconds"] for j in js]
        filter_only = [(j["wall_seconds"] - j["filter"] - j["predictor"]) / (j["wall_seconds"] - j["predictor"]) for j in js]
        filt = m.pop("filter", {})
        penalty = m.pop("correction_penalty", None)
        shown = ", ".join(f"{k.replace('_', ' ')} {'off' if v is None else v}" for k, v in sorted(filt.items()))
        config = (f"training filter: {shown}" if shown else "the default training filter") + f"; correction penalty β {penalty}"
        if m:
            config += "; " + ", ".join(f"{k} {v}" for k, v in sorted(m.items()))
        if grid != "{}":
            config += f"; grid config `{grid}`"
        refits = f"warm, {warm} epochs" if warm else "from scratch"
        each = lambda k: ", ".join(f"{j[k]:.0f}" for j in js)
        span = lambda xs: f"{statistics.median(xs):.2f} [{min(xs):.2f}, {max(xs):.2f}]"
        rows.append(f"| {task} | {config} | {refits} | {', '.join(str(j['seed']) for j in js)} | {each('physics')} | {each('filter')} | "
                    f"{each('predictor')} | {span(share)} | {span(filter_only)} |")
    return "\n".join(rows) + (f"\n\nFrom the jobs' `train/metrics.jsonl` under `{r['source']}`, "
                              "by `tools/shield_overhead.py sweep`.")


def sweep_headline():
    """The multi-seed headline (`make sweep-headline`): mean and IQM over seeds per method."""
    with open(os.path.join(ROOT, "docs", "src", "results", "sweep-headline", "report.json")) as f:
        r = json.load(f)
    rows = [
        "| task | method | seeds | return: mean | return: IQM | cost: mean | cost: IQM |",
        "|---|---|---|---|---|---|---|",
    ]
    order = {t: i for i, t in enumerate(TASK_NAMES)}
    rank = lambda m: 2 if " + filter" in m else (1 if m.startswith(("mappo-lag", "mappo-pidlag")) else 0)
    groups = sorted(r["groups"], key=lambda g: (order[g["task"]], rank(g["method"])))
    for g in groups:
        ret, cost = g["episode_return"], g["episode_cost"]
        digits = 0 if abs(ret["mean"]["estimate"]) >= 100 else 1
        name = "MAPPO + MPC filter" if " + filter" in g["method"] else _method_name(g["method"])
        rows.append(
            f"| {TASK_NAMES[g['task']]} | {name} | {len(g['seeds'])} | {_cell(ret['mean'], digits)} | "
            f"{_cell(ret['iqm'], digits)} | {_cell(cost['mean'])} | {_cell(cost['iqm'])} |"
        )
    return "\n".join(rows)


def side_by_side():
    rows = [
        "| MaMuJoCo stack | task (their env) | agents' actuators (ours / theirs, by joint) | local obs size | obs max abs diff (unit quaternion) | one step: qpos / qvel max abs diff | MuJoCo 3.17 on their XML: vs them / vs ours (qpos) |",
        "|---|---|---|---|---|---|---|",
    ]
    for stack, replay in (("mamujoco-side-by-side-paper-stack", "mujoco317-replay-of-paper-stack"),
                          ("mamujoco-side-by-side", "mujoco317-replay-of-current-stack")):
        with open(os.path.join(ROOT, "docs", "results", f"{stack}.json")) as f:
            s = json.load(f)
        with open(os.path.join(ROOT, "docs", "results", f"{replay}.json")) as f:
            r = {t["task"]: t for t in json.load(f)["tasks"]}
        for t in s["tasks"]:
            parts = " / ".join(
                f"{'+'.join(a)} ~ {'+'.join(b)}" for a, b in zip(t["partitions_ours"], t["partitions_mamujoco"]))
            dims = f"{', '.join(map(str, t['local_obs_dims_ours']))} / {', '.join(map(str, t['local_obs_dims_mamujoco']))}"
            e = lambda x: "– (sizes differ)" if x is None else f"{x:.1e}"
            obs = f"{e(t['obs_max_abs_diff'])} ({e(t['obs_max_abs_diff_unit_quaternion'])})"
            step = f"{t['step_qpos_max_abs_diff']:.1e} / {t['step_qvel_max_abs_diff']:.1e}"
            rr = r[t["task"]]
            rep = f"{rr['qpos_vs_dumped_mamujoco']:.1e} / {rr['qpos_vs_ours']:.1e}"
            rows.append(f"| {s['mamujoco_versions']} | {t['task']} ({t['mamujoco_env']}) | {parts} | {dims} | {obs} | {step} | {rep} |")
    return "\n".join(rows)


def shield_on_mamujoco():
    with open(os.path.join(ROOT, "docs", "results", "shield-on-mamujoco.json")) as f:
        s = json.load(f)
    rows = [
        f"| task (MaMuJoCo env) | policy | shield | return | cost (mean / costliest episode) | episodes over {s['cost_limit']:g} | fell | interventions per episode | median filter ms | deepsafempc's own env (committed eval): return at cost |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for t in s["tasks"]:
        for mode in ("off", "shield"):
            m = t["modes"][mode]
            eps = m["episodes"]
            n = len(eps)
            inter = f"{sum(e['interventions'] for e in eps) / n:.0f}" if mode == "shield" else "–"
            ms = f"{sorted(e['solve_ms_median'] for e in eps)[n // 2]:.2f}" if mode == "shield" else "–"
            ours = t["deepsafempc_eval"].get(mode)
            own = f"{ours['mean_return']:,.1f} at {ours['mean_cost']:.1f}" if ours else "–"
            rows.append(
                f"| {t['task']} ({t['mamujoco_env']}) | `{t['policy']}` | {'on' if mode == 'shield' else 'off'} "
                f"| {m['mean_return']:,.1f} | {m['mean_cost']:.1f} / {m['max_episode_cost']:g} "
                f"| {m['episodes_over_limit']} of {n} | {m['terminated']} | {inter} | {ms} | {own} |")
    rows.append("")
    rows.append(f"{s['stack']} (the paper's stack), reset seeds {s['reset_seeds']} of MaMuJoCo's own reset "
                f"noise, deterministic policy, {s['machine']}; by `python/shield_on_mamujoco.py`.")
    return "\n".join(rows)


RENDERERS = {"shielded-table": shielded_table.table, "shield-on-mamujoco": shield_on_mamujoco, "python-bench": python_bench,
             "mamujoco-side-by-side": side_by_side, "fidelity-pointwise": fidelity_pointwise,
             "bench-rapier": bench_rapier,
             "bench-mujoco": lambda: bench_rapier("bench-mujoco"), "bench-mujoco-ratios": bench_mujoco_ratios, "bench-mpc": bench_mpc, "bench-train": bench_train, "bench-train-backends": bench_train_backends,
             "speed-before-after": speed_before_after, "warm-refits": warm_refits, "speed-mpc-before-after": speed_mpc_before_after,
             "speed-mpc-condensing": lambda: speed_mpc_before_after("mpc-condensing"),
             "speed-mpc-vjp": lambda: speed_mpc_before_after("mpc-vjp"), "speed-mpc-qp-share": speed_mpc_qp_share,
             "speed-shield-overhead": speed_shield_overhead, "speed-shield-overhead-tuning": speed_shield_overhead_tuning, "speed-bench-train": speed_bench_train,
             "speed-before-after-physics": lambda: speed_before_after("speed/physics"),
             "speed-bench-train-physics": lambda: speed_bench_train("speed/physics"),
             "speed-bench-step-physics": lambda: speed_bench_step("speed/physics"),
             "speed-before-after-rollout": lambda: speed_before_after("speed/rollout"),
             "speed-bench-train-rollout": lambda: speed_bench_train("speed/rollout"),
             "speed-before-after-layout": lambda: speed_before_after("speed/layout"),
             "speed-bench-step-layout": lambda: speed_bench_step("speed/layout"),
             "sweep-headline": sweep_headline, "suite-table": suite_table.table,
             "protocol-final": protocol_table.table,
             "protocol-final-full": lambda: protocol_table.table(compact=False),
             "protocol-final-pairs": protocol_table.pairs,
             "lag-tuning": lambda: report_table.table(
                 os.path.join(ROOT, "docs", "src", "results", "lag-tuning", "report.json")),
             "shield-ablation": lambda: report_table.table(
                 os.path.join(ROOT, "docs", "src", "results", "shield-ablation", "report.json")),
             "protocol": lambda: report_table.table(
                 os.path.join(ROOT, "docs", "src", "results", "protocol", "report.json")),
             "credited-action": lambda: report_table.table(
                 os.path.join(ROOT, "docs", "src", "results", "credited-action", "report.json")),
             "safe-return": safe_return, "safe-return-pairs": safe_return_pairs,
             "safe-return-summary": safe_return_summary, "training-filter-proxy": training_filter_proxy, "economic-filter-tuning": economic_filter_tuning, "episode-guarantee": episode_guarantee, "swimmer-filter": swimmer_filter, "predictor-fit-study": predictor_fit, "predictor-yaw": predictor_yaw, "deployment-predictor": deployment_predictor, "deployment-predictor-shipped": deployment_predictor_shipped, "qp-tolerance": qp_tolerance, "move-blocking": move_blocking, "tasks": eval_tables.tasks,
             "mpc-table": eval_tables.mpc_table,
             "mpc-table-mujoco": lambda: eval_tables.mpc_table("mpc-table-mujoco"),
             "filter-comparison": eval_tables.filter_comparison, "mpc-targets": eval_tables.mpc_targets,
             "predictor-table": eval_tables.predictor_table, "shield-training": eval_tables.shield_training,
             "predictor-fit": eval_tables.predictor_fit,
             "learning-results": learning_tables.learning_results, "transfer": learning_tables.transfer,
             "fidelity-ensembles": validation_tables.fidelity_ensembles,
             "crosscheck-live": validation_tables.crosscheck_live,
             "crosscheck-states": validation_tables.crosscheck_states,
             "crosscheck-runs": validation_tables.crosscheck_runs, "soak": validation_tables.soak,
             "crosscheck-fresh": validation_tables.crosscheck_fresh,
             "crosscheck-fresh-before-after":
                 lambda: validation_tables.crosscheck_fresh("speed/crosscheck-fresh-before-after.json")}
MARKED = re.compile(r"(<!-- ([a-z-]+):begin -->\n)(.*?)(<!-- \2:end -->)", re.S)


# A figure inside a sentence: `<!--v FILE#POINTER FORMAT-->text<!--/v-->`, the text being the
# value at the JSON pointer (RFC 6901) in the committed FILE, formatted by the Python format spec
# FORMAT (a list's values joined by ", "); `#P÷Q` is the ratio of two values of FILE in percent,
# `#1−P` one minus the value (a probability of the reverse comparison).
VALUE = re.compile(r"(<!--v (\S+?)#(\S+?) (\S+?)-->)(.*?)(<!--/v-->)", re.S)


def pointed(doc, pointer, where):
    node = doc
    for part in pointer.lstrip("/").split("/"):
        part = part.replace("~1", "/").replace("~0", "~")
        try:
            node = node[int(part)] if isinstance(node, list) else node[part]
        except (KeyError, IndexError, ValueError):
            sys.exit(f"{where}: no {pointer!r} in the JSON")
    return node


def value_text(path, pointer, fmt):
    doc = measured.load(path, "the command that wrote it")
    where = f"{path}#{pointer}"
    if "÷" in pointer:
        num, den = (pointed(doc, p, where) for p in pointer.split("÷"))
        return format(100.0 * num / den, fmt)
    if pointer.startswith("1−"):  # a probability's complement: P(B better) from P(A better)
        return format(1.0 - pointed(doc, pointer[len("1−"):], where), fmt)
    v = pointed(doc, pointer, where)
    return ", ".join(format(x, fmt) for x in v) if isinstance(v, list) else format(v, fmt)


def rendered(text):
    def one(m):
        name = m.group(2)
        if name not in RENDERERS:
            sys.exit(f"unknown table {name!r} (known: {', '.join(RENDERERS)})")
        return f"{m.group(1)}{RENDERERS[name]()}\n{m.group(4)}"

    def figure(m):
        return f"{m.group(1)}{value_text(m.group(2), m.group(3), m.group(4))}{m.group(6)}"
    return VALUE.sub(figure, MARKED.sub(one, text))


def main(argv):
    if len(argv) < 3 or argv[1] not in ("--write", "--check"):
        sys.exit(__doc__)
    stale = []
    for path in argv[2:]:
        with open(path) as f:
            text = f.read()
        new = rendered(text)
        if argv[1] == "--write" and new != text:
            with open(path, "w") as f:
                f.write(new)
        elif new != text:
            stale.append(path)
    if stale:
        sys.exit(f"tables differ from their JSON in {', '.join(stale)}: run tools/tables.py --write {' '.join(stale)}")
    done = "rendered" if argv[1] == "--write" else "matches its JSON"
    print(f"{len(argv) - 2} files: every generated table {done}")


if __name__ == "__main__":
    main(sys.argv)
