#!/usr/bin/env python3
"""Keeps the first N control steps of a reference trajectory file (header, init, actions and
every per-step column), for the robots whose full 1,000-step files would make the packed
reference data too large for a crate (the Humanoid's 376-entry state: 3.7 MB a file). The
pointwise checks read 100 steps; the header says what was kept.

    python3 tools/refgen/compact.py IN OUT [N]   (default N = 200)
"""
import json
import sys


def main():
    src, dst = sys.argv[1], sys.argv[2]
    n = int(sys.argv[3]) if len(sys.argv) > 3 else 200
    d = json.load(open(src))
    total = len(d["actions"])
    d["actions"] = d["actions"][:n]
    d["steps"] = {k: ({a: x[:n] for a, x in v.items()} if isinstance(v, dict) else v[:n])
                  for k, v in d["steps"].items()}
    d["header"]["compacted"] = (f"first {n} of the {total} control steps of tools/refgen/gen_317.py's file "
                                "(tools/refgen/compact.py); everything else as written")
    with open(dst, "w") as f:
        json.dump(d, f, separators=(",", ":"))


if __name__ == "__main__":
    main()
