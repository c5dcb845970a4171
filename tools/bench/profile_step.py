#!/usr/bin/python3
"""profile_step.py: where the microseconds of one lockstep step and of one real-time sample go.

  tools/bench/profile_step.py [--out DIR] [--seconds S]

Runs Section V under `perf record` (Debian's linux-perf; software cpu-clock sampling, so it
works in a VM) and splits the CPU time of the loop's processes (ncs-plant ... ncs-record) by
shared object (kernel, Fast DDS, the C library, the emulator's own code, ...) and by symbol:

  lockstep_reliable     lockstep, control readers reliable (dds.lockstep_control: reliable, the
                        configuration before the second performance pass, 2026-12-15)
  lockstep_best_effort  lockstep, the default (best-effort control readers on loopback)
  realtime_1khz         real time at 1 kHz (section5_realtime.yaml, T = 1 ms)

Figures are CPU microseconds per step (or per sample) summed over every process of the loop,
so they add up to what one step costs the machine. Results: DIR/profile.md and profile.json.
As root the runs happen inside a private network namespace (unshare -n).
"""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PYTHON = "/usr/bin/python3"
FREQ = 2999
COMMS = ["ncs-plant", "ncs-sensor", "ncs-channel", "ncs-controller", "ncs-actuator", "ncs-record"]


def ensure_netns():
    if os.environ.get("NCS_IN_NETNS") or os.geteuid() != 0 or not shutil.which("unshare"):
        return
    script = "ip link set lo up && ip link set lo multicast on && exec \"$@\""
    env = dict(os.environ, NCS_IN_NETNS="1")
    os.execvpe("unshare", ["unshare", "-n", "--", "sh", "-c", script, "sh", PYTHON, os.path.abspath(__file__)] + sys.argv[1:], env)


def category(dso):
    d = os.path.basename(dso)
    if d.startswith("[kernel"):
        return "kernel"
    if "fastrtps" in d or "fastcdr" in d:
        return "Fast DDS"
    if d.startswith("libc.so") or d.startswith("libpthread") or d.startswith("ld-linux"):
        return "C library"
    if d.startswith("libstdc++") or d.startswith("libgcc"):
        return "C++ library"
    if d.startswith("ncs-") or d.startswith("libncs"):
        return "emulator"
    if "yaml" in d or "spdlog" in d or "fmt" in d:
        return "yaml/spdlog"
    return "other (" + d + ")"


def report(data, keys, per_comm=None):
    """(samples, key tuple) of the loop's processes, summed over them, largest first. (perf's
    --comms filter drops most shared objects when sorting by dso in 2.9-era perf 6.1: the
    comm is a sort key here and filtered in Python.) per_comm: a dict that gets the samples of
    each (comm, key tuple)."""
    p = subprocess.run(["perf", "report", "-i", data, "--stdio", "--no-children", "-q", "-t", "|",
                        "--sort", "comm," + keys, "-F", "sample,comm," + keys],
                       stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    agg = {}
    for line in p.stdout.splitlines():
        parts = [x.strip() for x in line.split("|")]
        if len(parts) < 3 or not parts[0].isdigit() or parts[1] not in COMMS:
            continue
        key = tuple(parts[2:]) if keys != "" else ()
        agg[key] = agg.get(key, 0) + int(parts[0])
        if per_comm is not None:
            per_comm[(parts[1], key)] = per_comm.get((parts[1], key), 0) + int(parts[0])
        agg.setdefault(("__comm__", parts[1]), 0)
        agg[("__comm__", parts[1])] += int(parts[0])
    comms = {k[1]: v for k, v in agg.items() if k[0] == "__comm__"}
    rows = sorted(((v, k) for k, v in agg.items() if k[0] != "__comm__"), reverse=True)
    return rows, comms


def by_process_part(comm_dso, us):
    """{process: {part: CPU us per step}}: each process but the channel's two handles one hop of
    the step, so this is the per-hop breakdown (the channels' figure covers both of them)."""
    out = {}
    for (comm, (d,)), n in comm_dso.items():
        parts = out.setdefault(comm, {})
        parts[category(d)] = parts.get(category(d), 0.0) + us(n)
    return out


def steps_of(run_dir, realtime):
    if realtime:
        s = json.load(open(os.path.join(run_dir, "summary.json")))
        return s["loops"][0].get("samples")
    for lf in os.listdir(os.path.join(run_dir, "logs")):
        if lf.startswith("plant"):
            m = re.search(r"lockstep: (\d+) steps in ([0-9.]+) s", open(os.path.join(run_dir, "logs", lf), errors="replace").read())
            if m:
                return int(m.group(1))
    return None


def profile(name, scenario, sets, out, realtime):
    run_dir = os.path.join(out, name)
    data = os.path.join(out, name + ".perf.data")
    shutil.rmtree(run_dir, ignore_errors=True)
    cmd = ["perf", "record", "-F", str(FREQ), "-q", "-o", data, "--", PYTHON, os.path.join(ROOT, "tools", "ncs"), "run",
           os.path.join(ROOT, "scenarios", scenario), "--out", run_dir, "--no-plot", "--quiet"] + \
          [x for s in sets for x in ("--set", s)]
    env = dict(os.environ, NCS_NO_BUILD="1")
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    if p.returncode != 0:
        raise SystemExit(f"profile_step: {name}: the run failed:\n{p.stderr[-2000:]}")
    steps = steps_of(run_dir, realtime)
    comm_dso, comm_sym = {}, {}
    by_dso, by_comm = report(data, "dso", comm_dso)
    by_sym, _ = report(data, "dso,sym", comm_sym)
    total = sum(n for n, _ in by_dso)
    us = lambda n: n / FREQ * 1e6 / steps if steps else None  # noqa: E731
    cats = {}
    for n, (d,) in by_dso:
        cats[category(d)] = cats.get(category(d), 0) + n
    res = {"name": name, "scenario": scenario, "sets": sets, "steps": steps, "samples": total, "freq_hz": FREQ,
           "cpu_us_per_step": us(total),
           "by_category_us": {k: us(v) for k, v in sorted(cats.items(), key=lambda kv: -kv[1])},
           "by_process_us": {c: us(n) for c, n in sorted(by_comm.items(), key=lambda kv: -kv[1])},
           "top_symbols": [{"pct": 100.0 * n / total, "us": us(n), "symbol": f"{d} {sym}"} for n, (d, sym) in by_sym[:25]],
           "by_process_part_us": by_process_part(comm_dso, us),
           "top_emulator_symbols": [{"us": us(n), "symbol": f"{d} {sym}"} for n, (d, sym) in by_sym
                                    if category(d) == "emulator"][:15]}
    os.remove(data)
    shutil.rmtree(run_dir, ignore_errors=True)
    return res


def markdown(results):
    o = ["# Where a step goes (perf, cpu-clock sampling at %d Hz, the loop's processes only)\n" % FREQ]
    for r in results:
        o.append(f"## {r['name']}: {r['steps']} steps, {r['cpu_us_per_step']:.1f} CPU us per step (all processes)\n")
        o.append("| part | CPU us per step |")
        o.append("|---|---|")
        for k, v in r["by_category_us"].items():
            o.append(f"| {k} | {v:.1f} |")
        o.append("")
        o.append("| process | CPU us per step |")
        o.append("|---|---|")
        for k, v in r["by_process_us"].items():
            o.append(f"| {k} | {v:.1f} |")
        o.append("")
        pp = r.get("by_process_part_us") or {}
        cols = ["kernel", "Fast DDS", "C library", "C++ library", "emulator"]
        o.append("| process (hop) | " + " | ".join(cols) + " | other | all |")
        o.append("|---" * (len(cols) + 3) + "|")
        for comm in sorted(pp, key=lambda c: -sum(pp[c].values())):
            v = pp[comm]
            other = sum(x for k, x in v.items() if k not in cols)
            o.append(f"| {comm} | " + " | ".join(f"{v.get(c, 0.0):.1f}" for c in cols) +
                     f" | {other:.1f} | {sum(v.values()):.1f} |")
        o.append("")
        o.append("| the emulator's own code: top symbols | us per step |")
        o.append("|---|---|")
        for e in r.get("top_emulator_symbols", [])[:10]:
            o.append(f"| `{e['symbol'][:100]}` | {e['us']:.2f} |")
        o.append("")
        o.append("| top symbols | % | us per step |")
        o.append("|---|---|---|")
        for s in r["top_symbols"][:15]:
            o.append(f"| `{s['symbol'][:90]}` | {s['pct']:.1f} | {s['us']:.1f} |")
        o.append("")
    return "\n".join(o)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=os.path.join(ROOT, "results", "profile"))
    ap.add_argument("--seconds", type=float, default=200.0, help="simulated seconds of each lockstep run (100 steps per s)")
    ap.add_argument("--realtime-seconds", type=float, default=10.0)
    ap.add_argument("--only", default="", help="comma-separated profile names (default: all three)")
    a = ap.parse_args()
    if not shutil.which("perf"):
        raise SystemExit("profile_step: perf is missing: apt-get install linux-perf (tools/deps.sh)")
    ensure_netns()
    out = os.path.abspath(a.out)
    os.makedirs(out, exist_ok=True)
    d = f"clock.duration={a.seconds}"
    runs = {"lockstep_reliable": ("section5.yaml", [d, "dds.lockstep_control=reliable"], False),
            "lockstep_best_effort": ("section5.yaml", [d], False),
            "realtime_1khz": ("section5_realtime.yaml",
                              [f"clock.duration={a.realtime_seconds}", "clock.period=0.001", "recording.allow_loss=true"], True)}
    only = [x for x in a.only.split(",") if x]
    for x in only:
        if x not in runs:
            raise SystemExit(f"profile_step: --only: no profile '{x}' (one of {', '.join(runs)})")
    results = [profile(name, scen, sets, out, rt) for name, (scen, sets, rt) in runs.items() if not only or name in only]
    with open(os.path.join(out, "profile.json"), "w") as f:
        json.dump(results, f, indent=1)
    md = markdown(results)
    with open(os.path.join(out, "profile.md"), "w") as f:
        f.write(md + "\n")
    print(md)
    print(f"profile_step: {out}/profile.md, profile.json")


if __name__ == "__main__":
    main()
