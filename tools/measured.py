"""The caption naming the command and machine that wrote a measured JSON (its `measured`
record: see src/cli/machine.rs), shared by the table renderers."""
import datetime


def caption(record):
    m = record.get("measured")
    if m is None:
        return "\n\n(The JSON predates the machine record: command and machine as the text says.)"
    day = datetime.datetime.fromtimestamp(m["unix_time"], datetime.timezone.utc).strftime("%Y-%m-%d")
    return (f"\n\nMeasured by `{m['command']}` on {machine(m)}, deepsafempc {m['version']}, {day}.")


def machine(m):
    """`AMD EPYC (2.0 GHz, avx2, 2 logical CPUs, linux-x86_64)`; records before the clock and
    vector units were recorded name the model only."""
    clock = f"{m['cpu_mhz'] / 1000:.1f} GHz, {m['simd']}, " if m.get("cpu_mhz") else ""
    return f"{m['cpu']} ({clock}{m['logical_cpus']} logical CPUs, {m['platform']})"


def captions(records):
    """One caption per machine and day for several JSON files (e.g. one per seed), naming each
    command."""
    groups = {}
    for r in records:
        m = r.get("measured")
        if m is None:
            return caption(r)
        day = datetime.datetime.fromtimestamp(m["unix_time"], datetime.timezone.utc).strftime("%Y-%m-%d")
        key = (machine(m), m["version"], day)
        groups.setdefault(key, []).append(m["command"])
    out = ""
    for (where, version, day), commands in groups.items():
        listed = ", ".join(f"`{c}`" for c in commands)
        out += f"\n\nMeasured by {listed} on {where}, deepsafempc {version}, {day}."
    return out
