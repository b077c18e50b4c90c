"""What every table renderer shares: loading a committed JSON with an error that names the file
and what writes it, and the captions naming the command and machine of a measured JSON (its
`measured` record: see src/cli/machine.rs)."""
import datetime
import json
import os
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def load(path, written_by):
    """The JSON at `path` (absolute, or relative to the repository root); a missing, empty or
    malformed file stops the rendering with a message naming the file and `written_by`."""
    full = path if os.path.isabs(path) else os.path.join(ROOT, path)
    try:
        with open(full) as f:
            return json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        sys.exit(f"{os.path.relpath(full, ROOT)}: {e}; it is written by {written_by}")


def load_jsonl(path, written_by):
    """The records of a JSON-lines file, at least one."""
    full = os.path.join(ROOT, path)
    try:
        with open(full) as f:
            records = [json.loads(line) for line in f if line.strip()]
    except (OSError, json.JSONDecodeError) as e:
        sys.exit(f"{path}: {e}; it is written by {written_by}")
    if not records:
        sys.exit(f"{path} is empty; it is written by {written_by}")
    return records


def _day(m):
    return datetime.datetime.fromtimestamp(m["unix_time"], datetime.timezone.utc).strftime("%Y-%m-%d")


def machine(m):
    """`AMD EPYC (2.0 GHz, avx2, 2 logical CPUs, linux-x86_64)`; records from before the clock
    and vector unit were recorded name the model only."""
    clock = f"{m['cpu_mhz'] / 1000:.1f} GHz, {m['simd']}, " if m.get("cpu_mhz") else ""
    return f"{m['cpu']} ({clock}{m['logical_cpus']} logical CPUs, {m['platform']})"


def build(m):
    """`0.1.0 (revision d904b20)`; records from before the revision was recorded give the
    version only."""
    return m["version"] + (f" (revision {m['revision']})" if m.get("revision") else "")


def caption(record):
    """The caption of one measured JSON."""
    return captions([record])


def captions(records):
    """One caption per machine and day for a few JSON files (e.g. one per seed), naming each
    command; files from before the machine record are counted as such."""
    groups, unrecorded = {}, 0
    for r in records:
        m = r.get("measured")
        if m is None:
            unrecorded += 1
            continue
        groups.setdefault((machine(m), build(m), _day(m)), []).append(m["command"])
    out = "".join(f"\n\nMeasured by {', '.join(f'`{c}`' for c in dict.fromkeys(commands))} on {where}, deepsafempc {version}, {day}."
                  for (where, version, day), commands in groups.items())
    if unrecorded:
        out += f"\n\n({unrecorded} of these JSON files predate the machine record: command and machine as the text says.)"
    return out


def rows_caption(records, what="rows", script=None):
    """One line for many files of one command with different arguments (a table's rows): how
    many, the machines and dates, and the first command as an example (with the script that
    ran them, where one did)."""
    ms = [r["measured"] for r in records if "measured" in r]
    if not ms:
        return f"\n\n(The JSON of these {what} predates the machine record.)"
    days = sorted({_day(m) for m in ms})
    span = days[0] if len(days) == 1 else f"{days[0]} to {days[-1]}"
    missing = f" ({len(records) - len(ms)} without a machine record)" if len(ms) < len(records) else ""
    return (f"\n\n{len(ms)} {what}{missing}, measured on {', '.join(sorted({machine(m) for m in ms}))}, {span}, "
            f"deepsafempc {', '.join(sorted({build(m) for m in ms}))}; "
            + (f"written by `{script}`, " if script else "")
            + f"e.g. `{ms[0]['command']}`.")
