#!/usr/bin/env python3
"""Gymnasium 0.28.1's -v4 robots that MuJoCo 3 cannot load, rewritten in local coordinates.

MuJoCo 3 rejects `<compiler coordinate="global">` (hopper.xml, walker2d.xml). MuJoCo 2.3.3 (the
version MaMuJoCo 1.2.2 runs on) loads them, and its saver `mj_saveLastXML` writes the same model in
local coordinates, but with 6 significant digits. This script takes that file's structure and
writes every kinematic number back at full float64 precision from MuJoCo 2.3.3's compiled model:
body pos/quat, joint pos/axis/range/ref, geom size/pos/quat, actuator gear. The Humanoid's file
loads in MuJoCo 3 as it is; it goes through the same path so that all new robots come alike.

Then it checks the result: the written file, compiled by MuJoCo 2.3.3 again, against the original
(every compiled array, including the masses and inertias MuJoCo derives from the geoms).

Run with the paper stack's venv (mujoco 2.3.3, gymnasium 0.28.1):
    .venv-paper/bin/python tools/refgen/local_mjcf.py
Writes out/refdata/safety_gymnasium_v4/<robot>.source.xml (the verbatim Gymnasium file),
<robot>.local.xml, and local_mjcf_check.json (the check, and the original's compiled arrays).
"""

from __future__ import annotations

import os
import shutil
import tempfile
import xml.etree.ElementTree as ET

import gymnasium
import mujoco
import numpy as np

from common import GYMNASIUM_XML, NEW_ROBOTS, full, out_root, versions, write_json

OBJ = mujoco.mjtObj
COMPARED = [
    "body_pos", "body_quat", "body_mass", "body_inertia", "body_ipos", "body_iquat", "body_parentid",
    "jnt_type", "jnt_pos", "jnt_axis", "jnt_range", "jnt_limited", "jnt_stiffness", "jnt_solref", "jnt_solimp",
    "jnt_margin", "qpos0", "qpos_spring", "dof_damping", "dof_armature", "dof_frictionloss",
    "geom_type", "geom_size", "geom_pos", "geom_quat", "geom_friction", "geom_contype", "geom_conaffinity",
    "geom_condim", "geom_solref", "geom_solimp", "geom_solmix", "geom_margin", "geom_gap", "geom_bodyid",
    "actuator_gear", "actuator_ctrlrange", "actuator_ctrllimited", "actuator_trnid",
    "tendon_range", "tendon_limited", "wrap_prm",
]


def fmt(v) -> str:
    return " ".join(repr(float(x)) for x in np.atleast_1d(v))


def size_of(m, g) -> np.ndarray:
    n = {mujoco.mjtGeom.mjGEOM_SPHERE: 1, mujoco.mjtGeom.mjGEOM_CAPSULE: 2, mujoco.mjtGeom.mjGEOM_PLANE: 3}
    t = mujoco.mjtGeom(m.geom_type[g])
    if t not in n:
        raise SystemExit(f"geom {g}: type {t.name} is not handled")
    return m.geom_size[g][: n[t]]


def element_id(m, obj, el) -> int:
    name = el.get("name")
    if not name:
        raise SystemExit(f"an unnamed <{el.tag}> in the saved file: cannot match it to the model")
    i = mujoco.mj_name2id(m, obj, name)
    if i < 0:
        raise SystemExit(f"<{el.tag} name='{name}'> is not in the model")
    return i


def rewrite(m, saved_xml: str, source_name: str) -> str:
    root = ET.fromstring(saved_xml)
    root.find("compiler").set("angle", "radian")
    for el in root.iter("body"):
        b = element_id(m, OBJ.mjOBJ_BODY, el)
        el.set("pos", fmt(m.body_pos[b]))
        el.set("quat", fmt(m.body_quat[b]))
    for el in root.find("worldbody").iter("joint"):
        j = element_id(m, OBJ.mjOBJ_JOINT, el)
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            continue
        el.set("pos", fmt(m.jnt_pos[j]))
        el.set("axis", fmt(m.jnt_axis[j]))
        if m.jnt_limited[j]:
            el.set("range", fmt(m.jnt_range[j]))
        ref = m.qpos0[m.jnt_qposadr[j]]
        if ref != 0.0 or el.get("ref") is not None:
            el.set("ref", fmt(ref))
    for el in root.find("worldbody").iter("geom"):
        g = element_id(m, OBJ.mjOBJ_GEOM, el)
        el.set("size", fmt(size_of(m, g)))
        if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE:
            el.set("pos", fmt(m.geom_pos[g]))
            el.set("quat", fmt(m.geom_quat[g]))
    for i, el in enumerate(root.find("actuator")):
        if int(m.actuator_trntype[i]) != int(mujoco.mjtTrn.mjTRN_JOINT):
            raise SystemExit(f"actuator {i}: only joint transmissions are handled")
        el.set("gear", fmt(m.actuator_gear[i]))
    ET.indent(root)
    note = (
        f" {source_name} of gymnasium {gymnasium.__version__} in local coordinates: the structure of MuJoCo "
        f"{mujoco.mj_versionString()}'s mj_saveLastXML, its kinematic numbers at full precision from the same "
        "compiled model (tools/refgen/local_mjcf.py). "
    )
    return f"<!--{note}-->\n" + ET.tostring(root, encoding="unicode") + "\n"


def compare(a, b) -> dict:
    out = {}
    for f in COMPARED:
        x, y = np.asarray(getattr(a, f), dtype=float), np.asarray(getattr(b, f), dtype=float)
        if x.shape != y.shape:
            raise SystemExit(f"{f}: shapes {x.shape} and {y.shape} differ")
        out[f] = float(np.max(np.abs(x - y))) if x.size else 0.0
    return out


def main():
    od = os.path.join(out_root(), "safety_gymnasium_v4")
    os.makedirs(od, exist_ok=True)
    assets = os.path.join(os.path.dirname(gymnasium.__file__), "envs", "mujoco", "assets")
    check = {"versions": versions(), "max_abs_difference": {}}
    for robot in NEW_ROBOTS:
        src = os.path.join(assets, GYMNASIUM_XML[robot])
        shutil.copyfile(src, os.path.join(od, f"{robot}.source.xml"))
        m = mujoco.MjModel.from_xml_path(src)
        with tempfile.TemporaryDirectory() as tmp:
            saved = os.path.join(tmp, "saved.xml")
            mujoco.mj_saveLastXML(saved, m)
            text = rewrite(m, open(saved).read(), GYMNASIUM_XML[robot])
        path = os.path.join(od, f"{robot}.local.xml")
        with open(path, "w") as f:
            f.write(text)
        again = mujoco.MjModel.from_xml_path(path)
        diff = compare(m, again)
        check["max_abs_difference"][robot] = diff
        check.setdefault("compiled", {})[robot] = {f: np.asarray(getattr(m, f), dtype=float).tolist() for f in COMPARED}
        worst = max(diff.items(), key=lambda kv: kv[1])
        print(f"{robot}: written; largest compiled difference {worst[0]} {worst[1]:.3g}")
    check["note"] = (
        "max_abs_difference: max |original - local| over each compiled array, both compiled by the MuJoCo "
        "above: <robot>.source.xml (Gymnasium's file) and <robot>.local.xml. compiled: those arrays of the "
        "original, which gen_317.py compares with MuJoCo 3.17's compilation of the local file"
    )
    write_json(os.path.join(od, "local_mjcf_check.json"), full(check), compact_keys=())


if __name__ == "__main__":
    main()
