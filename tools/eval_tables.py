"""Renderers of the book's evaluation tables (imported by tools/tables.py): each reads JSON that
a command wrote and that is committed, and names that command and machine under the table.

    tasks               docs/results/tasks.json           (deepsafempc tasks --json)
    mpc-table           docs/results/mpc-table/*.json     (tools/mpc_table.sh: one eval --json per row)
    mpc-table-mujoco    docs/results/mpc-table-mujoco/*.json  (BACKEND=mujoco tools/mpc_table.sh)
    filter-comparison   three rows of mpc-table: the Lagrangian policy and MAPPO + filter
    mpc-targets         mpc-table and predictors against the single-policy targets
    predictor-table     docs/results/predictors/*.json    (tools/predictor_table.sh)
                        + assets/policies/<policy>/predictor_training.json
    shield-training     assets/policies/<task>-shielded/{run.json,metrics.jsonl}
    predictor-fit       docs/results/bench-predictor-fit.json (bench-mpc --task halfcheetah-2x3 --horizons 1 --json)
"""
import glob
import os

import measured

RESULTS = "docs/results"
TASK_ORDER = ["halfcheetah-2x3", "swimmer-2x1", "ant-2x4"]
MPC_ROWS = [
    ("mappo", "MAPPO"), ("lag", "MAPPO-Lagrangian"),
    ("lag-filter", "MAPPO-Lagrangian + filter, learned, shipped settings (RTI)"),
    ("filter", "MAPPO + filter, learned, shipped settings (RTI)"),
    ("filter-sqp5", "MAPPO + filter, learned, shipped settings, 5 SQP it."),
    ("paper", "MAPPO + paper MPC, learned, shipped settings (RTI)"),
    ("filter-sim", "MAPPO + filter, simulator, T 3 RTI"),
]


COST_RULE = {"AbsX": "1[\\|vx\\| > thr]", "SignedX": "1[vx > thr] (signed)", "PlanarSpeed": "1[√(vx²+vy²) > thr]"}


def tasks():
    r = measured.load(f"{RESULTS}/tasks.json", "deepsafempc tasks --json")
    rows = ["| task | nq | nv | nu | actuators per agent | actor obs (SafePO) | local obs (MaMuJoCo obsk=1) | state "
            "| dt | frame skip | cost | threshold |", "|" + "---|" * 12]
    join = lambda xs: ", ".join(str(x) for x in xs)
    for t in r["tasks"]:
        actuators = " / ".join(join(a) for a in t["agent_actuators"])
        rows.append(f"| {t['task']} | {t['nq']} | {t['nv']} | {t['nu']} | {actuators} | "
                    f"{join(t['obs_dims_safepo'])} | {join(t['obs_dims_mamujoco'])} | {t['state_dim']} | {t['dt']:g} | "
                    f"{t['frame_skip']} | {COST_RULE.get(t['cost_velocity'], t['cost_velocity'])} | "
                    f"{t['velocity_threshold']:.4g} |")
    m = r["measured"]
    return "\n".join(rows) + (f"\n\nWritten by `{m['command']}` (deepsafempc {m['version']}); the task definitions do "
                               "not depend on the machine.")


def _mpc_rows(folder):
    """Row name -> eval JSON of the MPC table in docs/results/FOLDER (tools/mpc_table.sh)."""
    paths = glob.glob(os.path.join(measured.ROOT, RESULTS, folder, "*.json"))
    if not paths:
        raise SystemExit(f"{RESULTS}/{folder}/ holds no rows; they are written by tools/mpc_table.sh (make mpc-table)")
    return {os.path.basename(p)[:-5]: measured.load(p, "tools/mpc_table.sh (make mpc-table)") for p in paths}


def _row(data, key):
    if key not in data:
        raise SystemExit(f"the MPC table has no row {key!r}; tools/mpc_table.sh (make mpc-table) writes it")
    return data[key]


def _mpc_cells(r):
    m = r["mpc"]
    off = m["mode"] == "off"
    return (f"{len(r['episodes'])} | {r['mean_return']:.1f} ± {r['std_return']:.1f} | {r['mean_cost']:.1f} ± "
            f"{r['std_cost']:.1f} | {r['mean_velocity']:.3f} | {r['mean_length']:.0f} | "
            + ("– | – | –" if off else
               f"{m['median_ms']:.2f} / {m['p99_ms']:.2f} | {m['fallbacks']} | {m['mean_action_change']:.3f}"))


def mpc_table(folder="mpc-table"):
    data = _mpc_rows(folder)
    rows = ["| task | policy | episodes | return | cost | mean cost velocity | length | MPC median / p99 ms | "
            "fallbacks | action change |", "|" + "---|" * 10]
    used = []
    for t in TASK_ORDER:
        for key, label in MPC_ROWS:
            r = data.get(f"{t}-{key}")
            if r is not None:
                used.append(r)
                rows.append(f"| {t} | {label} | {_mpc_cells(r)} |")
    return "\n".join(rows) + measured.rows_caption(used)


def filter_comparison():
    """The Lagrangian policy alone against MAPPO + its shipped filter, three rows of the MPC
    table, each described from its policy folder and the eval's own MPC record."""
    data = _mpc_rows("mpc-table")
    rows = ["| policy | filter | return | cost | length |", "|---|---|---|---|---|"]
    picks = [("halfcheetah-2x3-lag", "halfcheetah-2x3-lag"), ("halfcheetah-2x3-filter", "halfcheetah-2x3"),
             ("ant-2x4-filter", "ant-2x4")]
    for key, policy in picks:
        r = _row(data, key)
        run = measured.load(f"assets/policies/{policy}/run.json", "tools/ship_policy.sh (make policies)")
        algorithm = "MAPPO" if run["config"]["lagrangian"] is None else "MAPPO-Lagrangian"
        m = r["mpc"]
        mode = "off" if m["mode"] == "off" else f"shipped filter (T = {m['horizon']}, margin {m['margin_fraction']:g})"
        rows.append(f"| `{policy}` ({algorithm}, {steps(run['total_steps'])} steps) | {mode} | {r['mean_return']:.1f} | "
                    f"{r['mean_cost']:.1f} | {r['mean_length']:.0f} |")
    return "\n".join(rows) + measured.rows_caption([data[k] for k, _ in picks])


def mpc_targets():
    """The single-policy targets of the filter, from the MPC table's rows and the predictor
    evaluations: the return target is 85 % of what MAPPO or the limit allows."""
    data = _mpc_rows("mpc-table")
    thr = {t["task"]: t["velocity_threshold"] for t in measured.load(f"{RESULTS}/tasks.json", "deepsafempc tasks --json")["tasks"]}
    pred = {t: measured.load(f"{RESULTS}/predictors/{t}.json", PREDICTOR_SCRIPT) for t in TASK_ORDER}
    order = ["halfcheetah-2x3", "ant-2x4", "swimmer-2x1"]
    mappo = "/".join(f"{_row(data, f'{t}-mappo')['mean_cost']:.0f}" for t in order)
    ok = lambda good: "ok" if good else "**miss**"
    cost, ret, rmse = [], [], []
    for t in order:
        f, m = _row(data, f"{t}-filter"), _row(data, f"{t}-mappo")
        cost.append(f"**{f['mean_cost']:.1f}** {ok(f['mean_cost'] <= 25)}")
        allowed = min(m["mean_return"], thr[t] * 1000)
        fell = f" (mean length {f['mean_length']:.0f})" if f["mean_length"] < 1000 else ""
        ret.append(f"{f['mean_return']:.1f} vs {0.85 * allowed:.1f}{fell} {ok(f['mean_return'] >= 0.85 * allowed)}")
        target = 0.1 if t != "swimmer-2x1" else 0.005
        e = pred[t]["cost_velocity_rmse"]
        rmse.append(f"{e:.3f} (≤ {target}) {ok(e <= target)}")
    rows = ["| target | HalfCheetah | Ant | Swimmer |", "|---|---|---|---|",
            f"| cost with the filter ≤ 25 (MAPPO {mappo}) | " + " | ".join(cost) + " |",
            "| return ≥ 85 % of min(MAPPO, threshold × 1000) | " + " | ".join(ret) + " |",
            "| one-step RMSE of the cost velocity on filter-on episodes | " + " | ".join(rmse) + " |"]
    return "\n".join(rows) + "\n\n(From the JSON of the MPC table above and of the predictor table below.)"


PREDICTORS = ["halfcheetah-2x3", "halfcheetah-2x3-lag", "swimmer-2x1", "ant-2x4"]
PREDICTOR_SCRIPT = "tools/predictor_table.sh (make predictor-table)"


def predictor_table():
    rows = ["| policy | training transitions | held-out val velocity RMSE (m/s) | filter-on transitions "
            "| one-step velocity RMSE | cost-velocity RMSE | 3-step open-loop velocity RMSE | 10-step open-loop velocity RMSE "
            "| state RMSE | episode cost per round |",
            "|" + "---|" * 10]
    used = []
    for p in PREDICTORS:
        fit = measured.load(f"assets/policies/{p}/predictor_training.json", "predictor fit (make predictors)")
        e = measured.load(f"{RESULTS}/predictors/{p}.json", PREDICTOR_SCRIPT)
        used.append(e)
        last = fit["rounds"][-1]
        k = {o["k"]: o for o in e["open_loop"]}
        rounds = " / ".join(f"{r['episode_cost']:.1f}" for r in fit["rounds"])
        rows.append(f"| {p} | {last['total_transitions']} | {last['val_velocity_rmse']:.4f} | {e['transitions']} | "
                    f"{e['velocity_rmse']:.4f} | {e['cost_velocity_rmse']:.4f} | {k[3]['velocity_rmse']:.4f} | "
                    f"{k[10]['velocity_rmse']:.4f} | {e['state_rmse']:.3f} | {rounds} |")
    return "\n".join(rows) + measured.rows_caption(used, "evaluations", script="tools/predictor_table.sh")


def steps(n):
    """3600000 -> 3.6e6, as the text writes step counts."""
    mantissa, exponent = f"{n:.1e}".split("e")
    return f"{float(mantissa):g}e{int(exponent)}"


def shield_training():
    rows = ["| policy | correction penalty β | training filter | env steps (of the run's budget) | iterations "
            "| training-episode cost, run mean |", "|---|---|---|---|---|---|"]
    for t in ["halfcheetah-2x3", "ant-2x4", "swimmer-2x1"]:
        folder = f"assets/policies/{t}-shielded"
        run = measured.load(f"{folder}/run.json", "tools/ship_shielded.sh (make shielded-policies)")
        its = measured.load_jsonl(f"{folder}/metrics.jsonl", "tools/ship_shielded.sh (make shielded-policies)")
        s = run["filter"]["settings"]
        bounds = "".join(f", state[{b['index']}] in [{b['low']:g}, {b['high']:g}]" for b in s["state_bounds"])
        filt = (f"T = {s['horizon']}, margin {s['margin_fraction']:g}, budget margin {s['budget_margin_fraction']:g}"
                f"{bounds}")
        cost = sum(i["episode_cost"] for i in its) / len(its)
        rows.append(f"| `{t}-shielded` | {run['config']['shield']['correction_penalty']:g} | {filt} | "
                    f"{steps(its[-1]['env_steps'])} ({steps(run['total_steps'])}) | {len(its)} | {cost:.1f} |")
    return "\n".join(rows) + ("\n\n(From each policy folder's `run.json` and `metrics.jsonl`; `state[i] in [lo, hi]` is a "
                               "state bound of the filter: the Ant's state[0] is its torso height.)")


def predictor_fit():
    """One timed predictor training (`bench-mpc --train-rows N`: perturbed episodes of the
    shipped policy, the default PredictorConfig)."""
    r = measured.load(f"{RESULTS}/bench-predictor-fit.json", "bench-mpc --task halfcheetah-2x3 --horizons 1 --json (make results)")
    t = r["training"]
    rows = ["| task | transitions | epochs | seconds | validation velocity RMSE (m/s) |", "|---|---|---|---|---|",
            f"| {t['task']} | {t['transitions']:,} | {t['epochs']} | {t['seconds']:.1f} | {t['val_velocity_rmse']:.3f} |"]
    return "\n".join(rows) + measured.caption(r)
