#!/usr/bin/env python3
"""Replays `side_by_side.py --dump`'s one-step transitions under the installed `mujoco` (only it
and numpy needed): the same XML, state and control, `frame_skip` mj_steps. Separates what a
MuJoCo release changes from what our reproduction changes: it prints, per task, the largest
difference of this MuJoCo's next state from the dumped MaMuJoCo one and from ours.

    .venv-mj317/bin/python python/replay_mujoco.py DUMP.json [--json OUT]
"""
import argparse
import json
import re

import mujoco
import numpy as np


def main():
    p = argparse.ArgumentParser()
    p.add_argument("dump")
    p.add_argument("--json")
    a = p.parse_args()
    with open(a.dump) as f:
        dumps = json.load(f)
    out = {"mujoco": mujoco.__version__, "tasks": []}
    for task, d in dumps.items():
        xml = d["xml"]
        removed = []
        if int(mujoco.__version__.split(".")[0]) >= 3 and 'collision="' in xml:
            # MuJoCo 3 dropped <option collision=...>. Swimmer-v4 says "predefined": only
            # <contact><pair>s collide, and it lists none, so nothing collides: in MuJoCo 3
            # that is the contact flag off (without it the body would touch the floor).
            predefined = 'collision="predefined"' in xml
            xml = re.sub(r'\s+collision="[^"]*"', "", xml)
            if predefined and "<pair" not in xml:
                xml = re.sub(r"(<option[^>]*?)\s*/>", r'\1><flag contact="disable"/></option>', xml, count=1)
                removed.append('option/@collision="predefined" -> <flag contact="disable"/>')
            else:
                removed.append("option/@collision")
        model = mujoco.MjModel.from_xml_string(xml)
        data = mujoco.MjData(model)
        diffs = {"vs_dumped_mamujoco": [0.0, 0.0], "vs_ours": [0.0, 0.0]}
        for r in d["records"]:
            mujoco.mj_resetData(model, data)
            data.qpos[:] = r["qpos"]
            data.qvel[:] = r["qvel"]
            mujoco.mj_forward(model, data)
            data.ctrl[:] = r["ctrl"]
            mujoco.mj_step(model, data, nstep=d["frame_skip"])
            for key, (q, v) in (("vs_dumped_mamujoco", r["mamujoco_next"]), ("vs_ours", r["ours_next"])):
                diffs[key][0] = max(diffs[key][0], float(np.max(np.abs(data.qpos - q))))
                diffs[key][1] = max(diffs[key][1], float(np.max(np.abs(data.qvel - v))))
        row = {"task": task, "dumped_from": d["mamujoco_versions"], "states": len(d["records"]), "xml_edits": removed,
               "qpos_vs_dumped_mamujoco": diffs["vs_dumped_mamujoco"][0],
               "qvel_vs_dumped_mamujoco": diffs["vs_dumped_mamujoco"][1],
               "qpos_vs_ours": diffs["vs_ours"][0], "qvel_vs_ours": diffs["vs_ours"][1]}
        out["tasks"].append(row)
        print(json.dumps(row))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
