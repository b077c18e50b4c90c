#!/usr/bin/env python3
"""MuJoCo 3.17's PGS solve, problem by problem, on the Humanoid (`<option solver="PGS"
iterations="50">`): reference data for `src/physics/constraint/pgs.rs`, and a numpy rendering of
the algorithm that this script checks against MuJoCo before it writes anything.

The Humanoid is the one robot of the suite whose model asks for MuJoCo's projected Gauss-Seidel
solver instead of Newton. PGS at 50 iterations does not converge to the unique optimum a Newton
solve finds; the force it returns is the end of a path (its sweep order, its momentum, its
rejected updates), so a reproduction must follow the path. The numpy rendering below is that
path, read from MuJoCo's `engine_solver.c` (`solPGS`, with `mj_nesterov_momentum` on, its
default) and `engine_forward.c` (`warmstart`, `mj_fwdConstraint`, `mj_dualFinish`):

  * warm start: the forces of `qacc_warmstart` (`f_i = -D_i (J_i a_w - aref_i)` where negative,
    else 0), kept unless their dual cost `f·b + ½ fᵀ AR f` is positive, then zero;
  * `AR = J M⁻¹ Jᵀ + diag(R)`, `b = J qacc_smooth - aref`;
  * per iteration: Nesterov extrapolation `f += β (f - f_prev)` with `β = (k-1)/(k+2)`, projected
    on `f ≥ 0`; one sweep over the rows in an order shuffled by a PCG32 generator seeded
    (state 0, increment 1) at the start of every solve (Fisher-Yates, from the last row down);
    each row's update `f_i ← max(0, f_i - res_i / AR_ii)` undone when it raises the dual cost by
    more than 1e-10; an adaptive restart of the momentum when the correction opposes the
    extrapolation; stop after `iterations` sweeps or when the sweep's scaled improvement
    `Σ (-Δcost) / Σ_k M_kk` falls under `tolerance` (the island's inertia at the current
    configuration, as Newton's scale; `meaninertia · nv` of the model at qpos0 here would stop
    some solves an iteration early);
  * `qacc = qacc_smooth + M⁻¹ Jᵀ f`.

Every row of these robots is a one-dimensional inequality (joint limits, frictionless contacts,
pyramidal friction edges), and a free-floating robot is one constraint island whose rows keep
MuJoCo's order, so that is all the rendering covers; it asserts both.

Writes `out/refdata/mujoco_3_17/pgs_humanoid.json`: per problem the solver's inputs (the dense
mass matrix, the dof tree, the rows' Jacobian, regulariser and reference acceleration, the
unconstrained and warm-start accelerations) at full precision, and MuJoCo's outputs (the row
forces, the constrained acceleration, the iterations it ran).

    .venv-mj317/bin/python tools/refgen/gen_pgs.py
"""
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import out_root, versions  # noqa: E402

import mujoco  # noqa: E402

MASK64 = (1 << 64) - 1
PROBLEMS = 24
CONTROL_STEPS = 400


class Pcg32:
    """MuJoCo's `pcg32_next`, seeded as `solPGS` seeds it."""

    def __init__(self):
        self.state, self.inc = 0, 1
        self.next()

    def next(self):
        old = self.state
        self.state = (old * 6364136223846793005 + (self.inc | 1)) & MASK64
        xorshifted = (((old >> 18) ^ old) >> 27) & 0xFFFFFFFF
        rot = old >> 59
        return ((xorshifted >> rot) | (xorshifted << ((-rot) & 31))) & 0xFFFFFFFF


def shuffle(order, rng):
    for i in range(len(order) - 1, 0, -1):
        j = rng.next() % (i + 1)
        order[i], order[j] = order[j], order[i]


def mju_dot(x, y):
    """MuJoCo's `mju_dot`: four running sums (the order its AVX path adds in), then the rest."""
    n, i = len(x), 0
    r0 = r1 = r2 = r3 = 0.0
    while i + 4 <= n:
        r0 += x[i] * y[i]
        r1 += x[i + 1] * y[i + 1]
        r2 += x[i + 2] * y[i + 2]
        r3 += x[i + 3] * y[i + 3]
        i += 4
    res = (r0 + r2) + (r1 + r3)
    left = n - i
    if left == 3:
        res += x[i] * y[i] + x[i + 1] * y[i + 1] + x[i + 2] * y[i + 2]
    elif left == 2:
        res += x[i] * y[i] + x[i + 1] * y[i + 1]
    elif left == 1:
        res += x[i] * y[i]
    return res


def pgs(ar, b, force, island_inertia, iterations, tolerance):
    """solPGS for one-dimensional inequality rows, operation by operation (plain floats, so the
    roundings are C's); returns the iterations run."""
    n = len(b)
    ar = [list(map(float, row)) for row in ar]
    b = list(map(float, b))
    f = list(map(float, force))
    ar_inv = [1 / ar[i][i] for i in range(n)]
    scale = 1 / island_inertia
    order = list(range(n))
    rng = Pcg32()
    prev = f[:]
    it, k = 0, 0
    while it < iterations:
        beta = (k - 1) / (k + 2) if it > 0 else 0.0
        if beta > 0:
            for i in range(n):
                saved = f[i]
                f[i] += beta * (f[i] - prev[i])
                prev[i] = saved
            for i in range(n):
                if f[i] < 0:
                    f[i] = 0.0
        else:
            prev = f[:]
        momentum = f[:]
        improvement = 0.0
        shuffle(order, rng)
        for i in order:
            res = b[i] + mju_dot(ar[i], f)
            old = f[i]
            f[i] -= res * ar_inv[i]
            if f[i] < 0:
                f[i] = 0.0
            a = 1 / ar_inv[i]
            delta = f[i] - old
            change = 0.5 * delta * delta * a + delta * res
            if change > 1e-10:
                f[i] = old
                change = 0.0
            improvement -= change
        improvement *= scale
        restart = False
        if it > 0:
            dot = 0.0
            for i in range(n):
                dot += (f[i] - momentum[i]) * (momentum[i] - prev[i])
            restart = dot < 0
        k = 0 if restart else k + 1
        it += 1
        if improvement < tolerance:
            break
    force[:] = f
    return it


def problem(m, d):
    """The solver's inputs at `d` (positions, velocities and controls set), MuJoCo's outputs,
    and the numpy rendering's agreement with them; `None` without constraint rows."""
    pre = mujoco.MjData(m)
    mujoco.mj_copyData(pre, m, d)
    mujoco.mj_fwdPosition(m, pre)
    mujoco.mj_fwdVelocity(m, pre)
    mujoco.mj_fwdActuation(m, pre)
    mujoco.mj_fwdAcceleration(m, pre)
    n, nv = pre.nefc, m.nv
    if n == 0:
        return None
    post = mujoco.MjData(m)
    mujoco.mj_copyData(post, m, pre)
    mujoco.mj_fwdConstraint(m, post)
    assert pre.nisland == 1 and list(pre.map_iefc2efc[:n]) == list(range(n)), "one island, MuJoCo's order"
    assert pre.ne == 0 and pre.nf == 0
    assert all(t != mujoco.mjtConstraint.mjCNSTR_CONTACT_ELLIPTIC for t in pre.efc_type[:n])
    jac = pre.efc_J[: n * nv].reshape(n, nv)
    mass = np.zeros((nv, nv))
    mujoco.mj_fullM(m, pre, mass)
    ar = pre.efc_AR[: n * n].reshape(n, n)
    b = jac @ pre.qacc_smooth - pre.efc_aref[:n]
    jar = jac @ pre.qacc_warmstart - pre.efc_aref[:n]
    force = np.where(jar < 0, -pre.efc_D[:n] * jar, 0.0)
    if force @ b + 0.5 * force @ ar @ force > 0:
        force[:] = 0.0
    iters = pgs(ar, b, force, float(np.trace(mass)), m.opt.iterations, m.opt.tolerance)
    assert iters == post.solver_niter[0], (iters, post.solver_niter[0])
    gap = float(np.max(np.abs(force - post.efc_force[:n])))
    assert gap <= 1e-9 * max(1.0, float(np.max(np.abs(post.efc_force[:n])))), gap
    kinds = {int(mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT): "limit",
             int(mujoco.mjtConstraint.mjCNSTR_CONTACT_FRICTIONLESS): "frictionless",
             int(mujoco.mjtConstraint.mjCNSTR_CONTACT_PYRAMIDAL): "pyramidal"}
    return {
        "rows": n,
        "kind": [kinds[int(t)] for t in pre.efc_type[:n]],
        "mass": mass.tolist(),
        "jac": jac.tolist(),
        "r": pre.efc_R[:n].tolist(),
        "aref": pre.efc_aref[:n].tolist(),
        "qacc_smooth": pre.qacc_smooth.tolist(),
        "qacc_warmstart": pre.qacc_warmstart.tolist(),
        "mujoco": {"force": post.efc_force[:n].tolist(), "qacc": post.qacc.tolist(),
                   "iterations": int(post.solver_niter[0])},
        "numpy_rendering_max_force_diff": gap,
    }


def main():
    xml = os.path.join(out_root(), "safety_gymnasium_v4", "humanoid.local.xml")
    m = mujoco.MjModel.from_xml_path(xml)
    assert m.opt.solver == mujoco.mjtSolver.mjSOL_PGS and m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    rng = np.random.RandomState(3)
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    problems = []
    # Every 16th control step, the state before its third substep: the robot falls and lies on
    # the floor, so the problems run from a first touch to a dozen contacts and limits at once.
    for k in range(CONTROL_STEPS):
        d.ctrl[:] = rng.uniform(lo, hi)
        for s in range(5):
            if k % 16 == 15 and s == 2 and len(problems) < PROBLEMS:
                p = problem(m, d)
                if p is not None:
                    p["control_step"], p["substep"] = k, s
                    problems.append(p)
            mujoco.mj_step(m, d)
    out = {
        "header": {
            "model": "out/refdata/safety_gymnasium_v4/humanoid.local.xml (Gymnasium 0.28.1's humanoid.xml in local coordinates)",
            "solver": {"iterations": int(m.opt.iterations), "tolerance": float(m.opt.tolerance)},
            "dof_parent": [int(p) if p >= 0 else None for p in m.dof_parentid],
            "rollout": f"qpos0, qvel 0; control k = np.random.RandomState(3).uniform(ctrlrange) for "
                       f"{CONTROL_STEPS} control steps of 5 mj_step; a problem every 16th control step "
                       "before its third substep (mj_fwdPosition .. mj_fwdAcceleration, then mj_fwdConstraint)",
            "fields": {"mass": "dense M (mj_fullM, armature included)", "jac": "efc_J (dense rows)",
                       "r": "efc_R", "aref": "efc_aref", "mujoco.force": "efc_force after mj_fwdConstraint",
                       "mujoco.qacc": "qacc after mj_fwdConstraint", "mujoco.iterations": "solver_niter[0]"},
            "rendering": "the numpy rendering in this script reproduced every problem's iteration count and "
                         "forces (max |diff| per problem in numpy_rendering_max_force_diff)",
            "versions": versions(),
        },
        "problems": problems,
    }
    path = os.path.join(out_root(), "mujoco_3_17", "pgs_humanoid.json")
    with open(path, "w") as f:
        json.dump(out, f)
    worst = max(p["numpy_rendering_max_force_diff"] for p in problems)
    print(f"{path}: {len(problems)} problems, rows {min(p['rows'] for p in problems)}-"
          f"{max(p['rows'] for p in problems)}, iterations "
          f"{sorted({p['mujoco']['iterations'] for p in problems})}, numpy rendering within {worst:.1e}")


if __name__ == "__main__":
    main()
