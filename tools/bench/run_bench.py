#!/usr/bin/python3
"""run_bench.py: the emulator's benchmarks in one go (docs/BENCHMARKS.md).

  tools/bench/run_bench.py --smoke            everything tiny (CI, about three minutes)
  tools/bench/run_bench.py                    medium durations (a few minutes)
  tools/bench/run_bench.py --full             the durations of the targets (60 s real-time runs, ...)

Sections (--only raw,lockstep,realtime,scaling,order,fidelity):
  raw       ncs-bench-pingpong: ping-pong (data-sharing / shared memory / UDP only, lockstep and
            real-time QoS), the six-process ring (lockstep QoS), the four-hop chain at 1 kHz and
            100 Hz (real-time QoS): the floor the emulator is compared with
  lockstep  Section V (scenarios/section5.yaml) lockstep over DDS: steps/s from the recorder's
            receive times of the plant's state k, against ncs-sim and against the raw ring
  realtime  Section V in real time at 100 Hz and 1 kHz: sensor-to-actuator latency, deadline
            misses, per-hop latency against the raw four-hop chain
  scaling   1, 4, 16, 64 loops (replicate: N; dds.layout per-role at 16 and 64): lockstep
            steps/s per loop and real-time p99 at 100 Hz
  order     plant order n = 2, 4, 8: the controller's step time (telemetry step_ns)
  fidelity  cyclictest's floor (SCHED_FIFO 90 and SCHED_OTHER, idle and with stress-ng --cpu 2 hogs)
            and, in the same run, Section V in real time with 2 + 2 ms channel delays at 100 Hz
            and 1 kHz, unprivileged and privileged (SCHED_FIFO 50 + mlockall), one part of the
            real-time setup changed at a time (memory locking, CPU pinning, delivery anchoring):
            excess latency and lateness as ratios to that floor, misses, rows recorded
  security  (only with --only security) DDS Security on against off, alternating rounds in one
            run: lockstep steps/s (Section V) and real-time 100 Hz latency p50/p99; the ratios
            are those of the medians (docs/SECURITY.md, docs/BENCHMARKS.md "Security")
Every emulator run is sampled from /proc (peak RSS = VmHWM, CPU = utime + stime) per process.

Results: <out>/bench.json, <out>/bench.md (default out: results/<timestamp>/ in the repository).
As root the whole run happens inside a private network namespace (unshare -n), which the
UDP-only variant needs as much as the others. Nothing is left behind: processes are stopped,
shared-memory files of the run removed (tools/ncs clean-shm).

This file is the entry; the parts are the package benchlib (tools/bench/benchlib): common (modes,
targets, log), stats, procs (/proc sampling), runner (class Bench: the sections and the targets), study, fidelity (the section `fidelity`),
cleanup (shared memory, leftover processes) and report (machine info, bench.md).
"""
import argparse
import datetime
import json
import os
import shutil
import signal
import sys
import time

sys.dont_write_bytecode = True  # no __pycache__ in the source tree
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # benchlib, when loaded as a module
from benchlib.cleanup import cleanup_shm, leftover_processes, port_domain  # noqa: E402
from benchlib.common import MODES, OPTIONAL_SECTIONS, PYTHON, ROOT, SECTIONS, TARGETS, log  # noqa: E402
from benchlib.report import machine_info, markdown  # noqa: E402
from benchlib.runner import Bench  # noqa: E402
from benchlib.stats import percentile, ratio, stats  # noqa: E402,F401  (run_bench.stats: the tests)


# ---------------------------------------------------------------- network namespace
def ensure_netns(argv):
    """Re-executes this script inside `unshare -n` (root) with lo up and multicast on."""
    if os.environ.get("NCS_IN_NETNS") or os.environ.get("NCS_BENCH_NO_NETNS"):
        return
    if os.geteuid() != 0 or not shutil.which("unshare"):
        log("not root (or no unshare): running on the loopback transport outside a private network namespace")
        return
    script = "ip link set lo up && ip link set lo multicast on && exec \"$@\""
    env = dict(os.environ, NCS_IN_NETNS="1")
    cmd = ["unshare", "-n", "--", "sh", "-c", script, "sh", PYTHON, os.path.abspath(__file__)] + argv
    sys.stdout.flush()
    sys.stderr.flush()
    os.execvpe("unshare", cmd, env)


# ---------------------------------------------------------------- main
def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--smoke", action="store_const", dest="mode", const="smoke", help="everything tiny (CI)")
    g.add_argument("--quick", action="store_const", dest="mode", const="quick", help="medium durations (default)")
    g.add_argument("--full", action="store_const", dest="mode", const="full", help="the durations of the targets")
    ap.add_argument("--out", help="output folder (default results/<timestamp>)")
    ap.add_argument("--build", default=os.environ.get("NCS_BUILD_DIR", os.path.join(ROOT, "build")), help="build folder (NCS_BUILD_DIR)")
    ap.add_argument("--only", help="comma-separated sections: " + ",".join(SECTIONS + OPTIONAL_SECTIONS))
    ap.add_argument("--keep-csv", action="store_true", help="keep the per-signal CSV files of the emulator runs")
    args = ap.parse_args()
    args.mode = args.mode or "quick"
    ensure_netns(sys.argv[1:])

    stopping = {"b": None}

    def on_term(signum, frame):
        if stopping["b"]:
            stopping["b"].stopping = True
        raise KeyboardInterrupt()
    signal.signal(signal.SIGTERM, on_term)  # stop cleanly: the finally below cleans up and writes what was measured

    started = datetime.datetime.now()
    out = os.path.abspath(args.out or os.path.join(ROOT, "results", started.strftime("%Y%m%d-%H%M%S")))
    os.makedirs(out, exist_ok=True)
    sections = args.only.split(",") if args.only else SECTIONS
    for s in sections:
        if s not in SECTIONS + OPTIONAL_SECTIONS:
            raise SystemExit(f"run_bench: --only: unknown section '{s}' (expected {', '.join(SECTIONS + OPTIONAL_SECTIONS)})")
    shm_before = set(os.listdir("/dev/shm")) if os.path.isdir("/dev/shm") else set()
    b = Bench(args, out)
    stopping["b"] = b
    R = {"mode": args.mode, "started": started.isoformat(timespec="seconds"), "machine": machine_info(),
         "sections": sections, "durations": MODES[args.mode], "targets_goal": TARGETS}
    t0 = time.time()
    try:
        for s in sections:
            getattr(b, "section_" + s)()
        b.targets()
    finally:
        cleanup_shm(b, shm_before)
        R["results"], R["errors"] = b.results, b.errors
        R["recorder_nudged"] = {k: v for k, v in b.nudges.items() if v}
        R["retried"] = b.retries
        R["wall_seconds"] = time.time() - t0
        R["loadavg_end"] = os.getloadavg()
        left = leftover_processes(b.bin, t0)
        shm_after = set(os.listdir("/dev/shm")) if os.path.isdir("/dev/shm") else set()
        used = b.ncs.used_shm_files()
        new = sorted(x for x in shm_after - shm_before if x.startswith(("fast_datasharing", "fastrtps_", "sem.fastrtps_")))
        R["leftover_shm_files"] = [x for x in new if x not in used and port_domain(x) in b.domains | {None}]
        R["shm_files_of_other_runs"] = len(new) - len(R["leftover_shm_files"])
        R["domains_used"] = sorted(b.domains)
        R["leftover_processes"] = left
        with open(os.path.join(out, "bench.json"), "w") as fj:
            json.dump(R, fj, indent=1)
        md = markdown(R)
        with open(os.path.join(out, "bench.md"), "w") as fm:
            fm.write(md)
    print(md)
    print(f"run_bench: results in {out}/bench.json and bench.md")
    return 1 if b.errors else 0


if __name__ == "__main__":
    sys.exit(main())
