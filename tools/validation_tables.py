"""Renderers of the fidelity, MuJoCo-backend and hardening tables (imported by tools/tables.py):

    fidelity-ensembles   docs/results/fidelity.json            (deepsafempc fidelity --ensemble --json)
    crosscheck-live      docs/results/crosscheck-seed*.json    (deepsafempc crosscheck --seed S --json, --features mujoco)
    crosscheck-states    the same files, state by state along MuJoCo's trajectory
    crosscheck-runs      the same files, every figure of the seed-0 file (the MuJoCo chapter)
    crosscheck-fresh     docs/results/crosscheck-fresh-seeds.json (tools/crosscheck_seeds.py, --features mujoco)
    crosscheck-fresh-before-after  docs/results/speed/crosscheck-fresh-before-after.json (the same, two builds)
    soak                 docs/results/soak.json                (deepsafempc soak --json, --features mujoco)
"""
import glob
import os
import statistics

import measured

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
RESULTS = os.path.join(ROOT, "docs", "results")
NAMES = {"halfcheetah-2x3": "HalfCheetah", "ant-2x4": "Ant", "swimmer-2x1": "Swimmer", "hopper-3x1": "Hopper",
         "walker2d-2x3": "Walker2d", "humanoid-9-8": "Humanoid"}
# The ensemble figures' field names, as the text calls them.
FIGURES = {"mean mean_x_velocity": "mean vx", "mean mean_sg_velocity": "mean cost velocity",
           "mean return_": "mean return"}


def _load(name, written_by):
    return measured.load(os.path.join("docs", "results", name), written_by)


_caption = measured.captions
CROSSCHECK_BY = "deepsafempc crosscheck --seed S --json (make mujoco-results)"


def fidelity_ensembles():
    r = _load("fidelity.json", "deepsafempc fidelity --ensemble --json (make results)")
    rows = ["| task, actions | runs | figure | ours | MuJoCo 3.17 | difference | tolerance | within |",
            "|" + "---|" * 8]
    for t in r["tasks"]:
        for e in t["ensembles"]:
            for m in e["metrics"]:
                figure = m["name"].split(": ", 1)[-1]
                rows.append(f"| {NAMES[t['task']]}, {e['kind']} | {e['runs']} | {FIGURES.get(figure, figure)} | {m['ours']:.4g} | "
                            f"{m['mujoco']:.4g} | {m['error']:.3g} | {m['target']:.3g} | {'yes' if m['pass'] else '**no**'} |")
    return "\n".join(rows) + _caption([r])


def _crosschecks():
    """(seed, JSON) of each committed crosscheck run, by seed."""
    out = []
    for path in glob.glob(os.path.join(RESULTS, "crosscheck-seed*.json")):
        seed = os.path.basename(path)[len("crosscheck-seed"):-len(".json")]
        if seed.isdigit():  # crosscheck-seed<N>.json only
            out.append((int(seed), _load(os.path.basename(path), CROSSCHECK_BY)))
    if not out:
        raise SystemExit(f"no docs/results/crosscheck-seed<N>.json; they are written by {CROSSCHECK_BY}")
    return sorted(out, key=lambda p: p[0])


def _err(x):
    return "0" if x == 0 else f"{x:.1e}"


def crosscheck_live():
    """Max |qpos error| at 20 / 100 steps, the reference runs once (they do not depend on the
    seed) and each seed's fresh run."""
    runs = _crosschecks()
    tasks = list(NAMES)
    rows = ["| run (max \\|qpos err\\| 20 / 100 steps) | " + " | ".join(NAMES[t] for t in tasks) + " |",
            "|" + "---|" * (len(tasks) + 1)]
    def cell(data, task, run):
        r = next((x for x in data["runs"] if x["task"] == task and x["run"] == run), None)
        return "–" if r is None else f"{_err(r['max_qpos_err_20'])} / {_err(r['max_qpos_err_100'])}"
    for kind in ("sine", "random", "zero"):
        rows.append(f"| {kind} (refdata actions) | " + " | ".join(cell(runs[0][1], t, kind) for t in tasks) + " |")
    for seed, data in runs:
        rows.append(f"| fresh, seed {seed} (noisy reset, ChaCha8 actions) | "
                    + " | ".join(cell(data, t, f"fresh (seed {seed})") for t in tasks) + " |")
    return "\n".join(rows) + _caption([d for _, d in runs])


def crosscheck_fresh(name="crosscheck-fresh-seeds.json"):
    """Per task and build: the fresh runs' max |qpos error| at 20 and 100 steps over all seeds
    (median, max, and how many miss the target)."""
    r = _load(name, "tools/crosscheck_seeds.py (make crosscheck-seeds)")
    t20, t100 = r["targets"]["steps_20"], r["targets"]["steps_100"]
    rows = [f"| build | task | seeds | 20 steps: median / max | over {t20:g} | 100 steps: median / max | over {t100:g} |",
            "|" + "---|" * 7]
    for task in NAMES:
        for b in r["builds"]:
            runs = [x for x in b["runs"] if x["task"] == task]
            if not runs:
                continue
            e20 = [x["max_qpos_err_20"] for x in runs]
            e100 = [x["max_qpos_err_100"] for x in runs]
            seeds = sorted(x["seed"] for x in runs)
            rows.append(f"| {b['label']} | {NAMES[task]} | {seeds[0]}–{seeds[-1]} | "
                        f"{_err(statistics.median(e20))} / {_err(max(e20))} | {sum(e > t20 for e in e20)} | "
                        f"{_err(statistics.median(e100))} / {_err(max(e100))} | {sum(e > t100 for e in e100)} |")
    return ("\n".join(rows) + f"\n\nRows by `{r['command']}`."
            + _caption([{"measured": b["measured"]} for b in r["builds"]]))


def crosscheck_states():
    runs = _crosschecks()
    rows = ["| task, run | steps | contact count differs | active contacts per state | Δ deepest penetration "
            "| Δ Σ normal force (rel.) | Δ Σ friction (rel.) | Δ qpos | Δ qvel |", "|" + "---|" * 9]
    found = {}
    for seed, data in runs:
        for s in data["same_state_steps"]:
            found.setdefault((s["task"], s["run"]), s["comparison"])  # reference runs repeat per seed
    kinds = ["zero", "sine", "random"]
    order = lambda k: (list(NAMES).index(k[0]), kinds.index(k[1]) if k[1] in kinds else 3, k[1])
    for task, run in sorted(found, key=order):
        c = found[(task, run)]
        rows.append(f"| {NAMES[task]}, {run} | {c['steps']} | {c['contact_count_mismatches']} | "
                    f"{c['mean_active_contacts']:.2f} | {_err(c['max_penetration_err'])} | "
                    f"{_err(c['max_normal_force_rel_err'])} | {_err(c['max_friction_force_rel_err'])} | "
                    f"{_err(c['max_qpos_err'])} | {_err(c['max_qvel_err'])} |")
    return "\n".join(rows) + _caption([d for _, d in runs])


def crosscheck_runs():
    seed, data = _crosschecks()[0]
    rows = ["| task | run | steps | max \\|qpos err\\| @20 / @100 | x end Rapier / MuJoCo | mean speed R / M "
            "| cost rate R / M | root height at rest R / M (HalfCheetah qpos[1], an offset; Ant qpos[2]) |",
            "|" + "---|" * 8]
    for r in data["runs"]:
        rest = ("" if r["rest_height_rapier"] is None
                else f"{r['rest_height_rapier']:.4f} / {r['rest_height_mujoco']:.4f}")
        rows.append(f"| {r['task']} | {r['run']} | {r['steps']} | {_err(r['max_qpos_err_20'])} / "
                    f"{_err(r['max_qpos_err_100'])} | {r['x_end_rapier']:.4f} / {r['x_end_mujoco']:.4f} | "
                    f"{r['mean_speed_rapier']:.4f} / {r['mean_speed_mujoco']:.4f} | {r['cost_rate_rapier']:.3f} / "
                    f"{r['cost_rate_mujoco']:.3f} | {rest} |")
    return "\n".join(rows) + _caption([data])


def soak():
    r = _load("soak.json", "deepsafempc soak --json (make mujoco-results)")
    rows = ["| task | backend | steps | perturbations | extreme actions | divergences caught | terminations "
            "| non-finite outputs | errors |", "|" + "---|" * 9]
    for s in r["runs"]:
        rows.append(f"| {s['task']} | {s['backend']} | {s['steps']:,} | {s['perturbations']:,} | "
                    f"{s['extreme_actions']:,} | {s['divergences_caught']:,} | {s['terminations']:,} | "
                    f"{s['non_finite_outputs']} | {s['errors']} |")
    return "\n".join(rows) + _caption([r])
