"""Ensembles for statistical fidelity checks: N noisy resets x one open-loop action sequence, MuJoCo 3.17.

Copied from the original reference data's `mujoco_3_17/gen_ensemble.py` and extended to Hopper-v4 and
Walker2d-v4 (reset noise U(-5e-3, 5e-3) on qpos and qvel; reward x_velocity + 1 - 1e-3 |a|^2 on every step,
the run continuing past the -v4 termination, which is recorded) and Humanoid-v4 (U(-1e-2, 1e-2) on both;
velocity of the mass centre of stale xipos; reward 1.25 x_velocity + 5 - 0.1 |a|^2; unhealthy outside
1 < z < 2). The original's text follows; it writes
into out/refdata/mujoco_3_17 now, and `python gen_ensemble.py --robots hopper,walker2d` makes only those.

Contact-rich runs (HalfCheetah, Ant) separate chaotically after a few dozen control steps, even between MuJoCo
versions, so a re-implementation is best compared on the statistics of many runs: the distribution of forward
distance, mean velocity, cost rate, return, flips and terminations over the same N initial states.

    python gen_ensemble.py                       # ensemble_<task>.json next to this file (seeds 100.., sine + random)
    python gen_ensemble.py --out DIR --seed0 S --kinds gait,bang

Initial states: -v4 reset noise (HalfCheetah, Ant: qpos0 + U(-0.1, 0.1), qvel = 0.1 N(0, 1); Swimmer: qpos0 +
U(-0.1, 0.1), qvel = U(-0.1, 0.1)) drawn with numpy default_rng(seed); Ant's quaternion is renormalised by
mj_forward as in gymnasium. Stored at full float64 precision, so any engine can start from exactly these states.
"""
import argparse, json, math, os, sys

import mujoco
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from common import out_root  # noqa: E402
from gen_317 import TASKS, load_model, make_actions  # noqa: E402

THR = {"halfcheetah": 3.227, "swimmer": 0.04891, "ant": 2.522, "hopper": 0.9613, "walker2d": 1.641,
       "humanoid": 0.58}
RESET_NOISE = {"hopper": 5e-3, "walker2d": 5e-3, "humanoid": 1e-2}


def mass_center(m, d):
    """Gymnasium's Humanoid-v4 `mass_center`, of xipos as mj_step leaves it."""
    mass = m.body_mass[:, None]
    return (np.sum(mass * d.xipos, axis=0) / np.sum(mass))[:2].copy()
N_STEPS = 1000


def actions_for(kind, nu, dt, seed):
    if kind in ("sine", "zero"):
        return make_actions(kind, nu, dt)
    t = np.arange(N_STEPS)[:, None]; j = np.arange(nu)[None, :]
    if kind == "random":
        return np.random.default_rng(seed).uniform(-1, 1, (N_STEPS, nu))
    if kind == "gait":
        return 0.6 * np.sin(2 * math.pi * t * dt * 0.9 + 0.7 * j) + 0.2 * np.sin(2 * math.pi * t * dt * 2.3)
    if kind == "bang":
        return np.where(((t - j) // 7) % 2 == 0, 1.0, -1.0) * np.ones((N_STEPS, nu))
    raise ValueError(kind)


def run(stem, m, qpos0, qvel0, acts):
    t = TASKS[stem]; fs = t["frame_skip"]; dt = m.opt.timestep * fs
    d = mujoco.MjData(m); torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "torso")
    d.qpos[:] = qpos0; d.qvel[:] = qvel0; mujoco.mj_forward(m, d)
    init_qpos, init_qvel = d.qpos.copy(), d.qvel.copy()
    vx, sg, cost, ret, term_at = [], [], 0, 0.0, None
    for k, a in enumerate(acts):
        q0 = d.qpos[0:2].copy(); x0 = d.xpos[torso][:2].copy(); c0 = mass_center(m, d)
        d.ctrl[:] = a; mujoco.mj_step(m, d, nstep=fs)
        ctrl = t["ctrl_cost_weight"] * float(np.sum(np.square(a)))
        if stem in ("hopper", "walker2d"):
            v = (d.qpos[0] - q0[0]) / dt; s = abs(v); r = v + 1.0 - ctrl
            z, angle = d.qpos[1], d.qpos[2]
            if stem == "hopper":
                rest = np.concatenate([d.qpos, d.qvel])[2:]
                healthy = np.all((-100 < rest) & (rest < 100)) and 0.7 < z and -0.2 < angle < 0.2
            else:
                healthy = 0.8 < z < 2.0 and -1.0 < angle < 1.0
            if not healthy and term_at is None:
                term_at = k
        elif stem == "humanoid":
            vxy = (mass_center(m, d) - c0) / dt; v = vxy[0]; s = float(np.hypot(*vxy))
            r = 1.25 * v + 5.0 - ctrl
            if not 1.0 < d.qpos[2] < 2.0 and term_at is None:
                term_at = k
        elif stem == "halfcheetah":
            v = (d.qpos[0] - q0[0]) / dt; s = abs(v); r = v - ctrl
        elif stem == "swimmer":
            v = (d.qpos[0] - q0[0]) / dt; s = v; r = v - ctrl
        else:
            vxy = (d.xpos[torso][:2] - x0) / dt; v = vxy[0]; s = float(np.hypot(*vxy)); r = v + 1.0 - ctrl
            healthy = np.isfinite(np.concatenate([d.qpos, d.qvel])).all() and 0.2 <= d.qpos[2] <= 1.0
            if not healthy and term_at is None:
                term_at = k
        vx.append(v); sg.append(s); cost += s > THR[stem]; ret += r
    up_z = float(d.xmat[torso][8])
    z_idx = {"halfcheetah": 1, "swimmer": None, "ant": 2, "hopper": 1, "walker2d": 1, "humanoid": 2}[stem]
    return dict(init_qpos=[float(x) for x in init_qpos], init_qvel=[float(x) for x in init_qvel],
                x_end=float(d.qpos[0]), mean_x_velocity=float(np.mean(vx)), mean_sg_velocity=float(np.mean(sg)),
                cost_rate=cost / len(acts), return_=ret, torso_z_end=None if z_idx is None else float(d.qpos[z_idx]),
                flipped=up_z < 0, ant_terminated_at=term_at)


def main():
    ap = argparse.ArgumentParser(); ap.add_argument("--out", default=os.path.join(out_root(), "mujoco_3_17"))
    ap.add_argument("--seed0", type=int, default=100)
    ap.add_argument("--n", type=int, default=20); ap.add_argument("--kinds", default="sine,random")
    ap.add_argument("--robots", default="halfcheetah,swimmer,ant,hopper,walker2d")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    for stem in a.robots.split(","):
        m, xml_note = load_model(stem); fs = TASKS[stem]["frame_skip"]; dt = m.opt.timestep * fs
        out = dict(task=stem, mujoco=mujoco.mj_versionString(), model=xml_note, dt=dt, frame_skip=fs, n_steps=N_STEPS,
                   velocity_threshold=THR[stem], reset_noise="see module docstring", seeds=list(range(a.seed0, a.seed0 + a.n)),
                   kinds={}, fields={"x_end": "qpos[0] after the last step", "mean_x_velocity": "mean of the per-step x velocity (finite difference as the -v4 env)",
                   "mean_sg_velocity": "mean of the Safety-Gymnasium cost velocity", "cost_rate": "fraction of steps with cost 1",
                   "return_": "sum of -v4 rewards over all steps (Ant: healthy reward 1 every step, run continues past termination)",
                   "torso_z_end": "root height coordinate after the last step (HalfCheetah, Hopper, Walker2d qpos[1], Ant qpos[2])",
                   "flipped": "torso z axis points down at the end", "ant_terminated_at": "first step of the -v4 unhealthy flag (Ant, Hopper, Walker2d)"})
        for kind in a.kinds.split(","):
            runs = []
            for seed in out["seeds"]:
                rng = np.random.default_rng(seed)
                if stem in RESET_NOISE:
                    c = RESET_NOISE[stem]
                    qpos = m.qpos0 + rng.uniform(-c, c, m.nq)
                    qvel = rng.uniform(-c, c, m.nv)
                else:
                    qpos = m.qpos0 + rng.uniform(-0.1, 0.1, m.nq)
                    qvel = rng.uniform(-0.1, 0.1, m.nv) if stem == "swimmer" else 0.1 * rng.standard_normal(m.nv)
                acts = actions_for(kind, m.nu, dt, seed)
                r = run(stem, m, qpos, qvel, acts); r["seed"] = seed; runs.append(r)
            summ = {k: dict(mean=float(np.mean([r[k] for r in runs])), std=float(np.std([r[k] for r in runs])))
                    for k in ("x_end", "mean_x_velocity", "mean_sg_velocity", "cost_rate", "return_")}
            summ["flipped_fraction"] = float(np.mean([r["flipped"] for r in runs]))
            out["kinds"][kind] = dict(actions=("formula: see actions_for() in gen_ensemble.py; random uses default_rng(seed)"), summary=summ, runs=runs)
        p = os.path.join(a.out, f"ensemble_{stem}.json"); json.dump(out, open(p, "w"), indent=1)
        print(stem, {k: v["summary"]["mean_x_velocity"] for k, v in out["kinds"].items()}, "->", os.path.basename(p))


if __name__ == "__main__":
    main()
