"""Shared table and helpers of the reference-data generators in this folder.

Extends the generators of the original reference data (`gen_common.py`, `gen_info.py`,
`mujoco_3_17/gen_317.py`, `gen_compiled.py`) from the three DeepSafeMPC tasks to the eight
Safety-Gymnasium multi-agent velocity tasks. The three original tasks' files are reproduced
unchanged (`make refdata` checks that); the new ones follow the same formats.
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))

# (scenario, agent_conf, task key in tasks.json, robot stem of the physics files).
TASKS = [
    ("HalfCheetah", "2x3", "halfcheetah", "halfcheetah"),
    ("Swimmer", "2x1", "swimmer", "swimmer"),
    ("Ant", "2x4", "ant", "ant"),
    ("Ant", "4x2", "ant_4x2", "ant"),
    ("HalfCheetah", "6x1", "halfcheetah_6x1", "halfcheetah"),
    ("Hopper", "3x1", "hopper", "hopper"),
    ("Walker2d", "2x3", "walker2d", "walker2d"),
    ("Humanoid", "9|8", "humanoid", "humanoid"),
]

# Robots whose Gymnasium 0.28.1 (-v4) file MuJoCo 3 cannot load as it is (global coordinates), or
# which the original data did not include: `local_mjcf.py` writes them in local coordinates.
NEW_ROBOTS = ["hopper", "walker2d", "humanoid"]
GYMNASIUM_XML = {"hopper": "hopper.xml", "walker2d": "walker2d.xml", "humanoid": "humanoid.xml"}

# Copied verbatim from safety_gymnasium/tasks/safe_multi_agent/tasks/velocity/safe_mujoco_multi.py
# (safety-gymnasium 1.0.0): TASK_VELCITY_THRESHOLD
SG_VELOCITY_THRESHOLD = {
    "Ant": {"2x4": 2.522, "4x2": 2.418},
    "HalfCheetah": {"6x1": 2.932, "2x3": 3.227},
    "Hopper": {"3x1": 0.9613},
    "Humanoid": {"9|8": 0.58},
    "Swimmer": {"2x1": 0.04891},
    "Walker2d": {"2x3": 1.641},
}

SG_COST_DEFINITION = (
    "safety-gymnasium 1.0.0 SafeMAEnv.step: velocity = sqrt(info['x_velocity']**2 + "
    "info.get('y_velocity', 0)**2) (HalfCheetah, Hopper and Walker2d have no y_velocity, so this is "
    "|x_velocity|); for Swimmer velocity = info['x_velocity'] (signed). "
    "cost = float(velocity > threshold), the same cost for every agent."
)


def sg_velocity(scenario: str, info: dict) -> float:
    """Safety-Gymnasium 1.0.0's multi-agent velocity (SafeMAEnv.step), applied to the -v4 info."""
    v = math.sqrt(info["x_velocity"] ** 2 + info.get("y_velocity", 0) ** 2)
    if scenario == "Swimmer":
        v = info["x_velocity"]
    return float(v)


def out_root() -> str:
    """Where the generators write: out/refdata (then `tools/pack_refdata.sh out/refdata`)."""
    d = os.path.join(ROOT, "out", "refdata")
    os.makedirs(d, exist_ok=True)
    return d


def versions() -> dict:
    import importlib.metadata as md

    import mujoco

    v = {
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "mujoco_mj_versionString": mujoco.mj_versionString(),
    }
    for pkg in ["gymnasium", "gymnasium-robotics", "pettingzoo", "numpy"]:
        try:
            v[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            pass
    return v


def _floats(x, finite):
    """`x` with every float mapped by `finite` (non-finite ones become None), recursively."""
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return finite(x) if math.isfinite(x) else None
    if isinstance(x, np.ndarray):
        return [_floats(e, finite) for e in x.tolist()]
    if isinstance(x, (list, tuple)):
        return [_floats(e, finite) for e in x]
    if isinstance(x, dict):
        return {k: _floats(v, finite) for k, v in x.items()}
    return x


def r6(x):
    """Round to 6 significant digits, recursively (floats, ints, bools, lists, arrays)."""
    return _floats(x, lambda v: float(f"{v:.6g}"))


def full(x):
    """Like r6 but keeps every bit (floats as Python writes them, which round-trips)."""
    return _floats(x, lambda v: v)


def round6_array(a: np.ndarray) -> np.ndarray:
    """6-significant-digit rounding that returns float64 values exactly as they are written."""
    return np.array([float(f"{v:.6g}") for v in np.asarray(a, dtype=np.float64).ravel()]).reshape(np.shape(a))


def write_json(path: str, obj: dict, compact_keys=("steps", "actions", "init")):
    """Writes JSON with a readable header and one line per big array."""
    parts = []
    for k, v in obj.items():
        if k in compact_keys and isinstance(v, dict):
            inner = ",\n".join(
                f"    {json.dumps(kk)}: {json.dumps(vv, separators=(',', ':'))}" for kk, vv in v.items()
            )
            parts.append(f"  {json.dumps(k)}: {{\n{inner}\n  }}")
        elif k in compact_keys:
            parts.append(f"  {json.dumps(k)}: {json.dumps(v, separators=(',', ':'))}")
        else:
            txt = json.dumps(v, indent=2)
            txt = txt.replace("\n", "\n  ")
            parts.append(f"  {json.dumps(k)}: {txt}")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        f.write("{\n" + ",\n".join(parts) + "\n}\n")


def log(*a):
    print(*a, file=sys.stderr, flush=True)
