#!/usr/bin/env python3
"""Cross-check the MJCF that deepsafempc generates from its URDF + sidecar assets against the
original -v4 XML, with the real MuJoCo (pip install mujoco==3.17.0).

    python3 tools/check_mjcf.py [--bin target/release/deepsafempc] [--refdata ../shared/refdata]

For each task: compiled dimensions, body masses/inertias and joint parameters (relative 1e-6), then
qpos over the first 100 control steps (Ant: 30) of the stored zero, sine and random actions, both
models stepped side by side from qpos0. Prints a table; exits 1 on a mismatch.
"""
import argparse, json, os, subprocess, sys, tempfile

import mujoco
import numpy as np

TASKS = [("halfcheetah-2x3", "halfcheetah", 5, 100), ("swimmer-2x1", "swimmer", 4, 100), ("ant-2x4", "ant", 5, 30)]


def load_source(refdata, stem):
    path = os.path.join(refdata, "safety_gymnasium_v4", f"{stem}.source.xml")
    xml = open(path).read()
    if stem == "swimmer":  # MuJoCo 3 removed option/@collision; same edit as refdata's gen_317.py
        xml = xml.replace(' collision="predefined"', "")
        xml = xml.replace('<geom conaffinity="1" condim="1" contype="1"', '<geom conaffinity="0" condim="1" contype="0"')
        xml = xml.replace('<geom conaffinity="1" condim="3" material="MatPlane"', '<geom condim="3" material="MatPlane" contype="0" conaffinity="0"')
    return mujoco.MjModel.from_xml_string(xml)


def rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.maximum(1e-12, np.maximum(np.abs(a), np.abs(b))))) if a.size else 0.0


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default=os.path.join(here, "..", "target", "release", "deepsafempc"))
    ap.add_argument("--refdata", default=os.path.join(here, "..", "..", "shared", "refdata"))
    a = ap.parse_args()
    ok = True
    for task, stem, fs, nsteps in TASKS:
        with tempfile.NamedTemporaryFile(suffix=".xml") as f:
            subprocess.run([a.bin, "export-mjcf", "--task", task, "--out", f.name], check=True, capture_output=True)
            ours = mujoco.MjModel.from_xml_path(f.name)
        src = load_source(a.refdata, stem)
        dims = (ours.nq, ours.nv, ours.nu, ours.nbody) == (src.nq, src.nv, src.nu, src.nbody)
        params = {
            "body_mass": rel(ours.body_mass, src.body_mass),
            "body_inertia": rel(ours.body_inertia, src.body_inertia),
            "body_ipos": float(np.max(np.abs(ours.body_ipos - src.body_ipos))),
            "dof_armature": rel(ours.dof_armature, src.dof_armature),
            "dof_damping": rel(ours.dof_damping, src.dof_damping),
            "jnt_stiffness": rel(ours.jnt_stiffness, src.jnt_stiffness),
            "jnt_range": rel(ours.jnt_range, src.jnt_range),
            "actuator_gear": rel(ours.actuator_gear[:, 0], src.actuator_gear[:, 0]),
            "geom_size": rel(ours.geom_size, src.geom_size),
            "qpos0": float(np.max(np.abs(ours.qpos0 - src.qpos0))),
        }
        worst_param = max(params.values())
        line = [f"{task}: dims {'ok' if dims else 'MISMATCH'}, max param diff {worst_param:.2e}"]
        for kind in ("zero", "sine", "random"):
            acts = json.load(open(os.path.join(a.refdata, "mujoco_3_17", f"{stem}_{kind}.json")))["actions"]
            d1, d2 = mujoco.MjData(ours), mujoco.MjData(src)
            mujoco.mj_forward(ours, d1)
            mujoco.mj_forward(src, d2)
            err = 0.0
            for k in range(nsteps):
                d1.ctrl[:] = acts[k]
                d2.ctrl[:] = acts[k]
                mujoco.mj_step(ours, d1, nstep=fs)
                mujoco.mj_step(src, d2, nstep=fs)
                err = max(err, float(np.max(np.abs(d1.qpos - d2.qpos))))
            line.append(f"{kind} qpos err ({nsteps} steps) {err:.2e}")
            ok &= err <= 1e-6
        ok &= dims and worst_param <= 1e-6
        print("; ".join(line))
        if worst_param > 1e-6:
            print("   ", {k: f"{v:.2e}" for k, v in params.items()})
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
