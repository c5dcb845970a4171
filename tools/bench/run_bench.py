#!/usr/bin/python3
"""run_bench.py: the emulator's benchmarks in one go (docs/BENCHMARKS.md).

  tools/bench/run_bench.py --smoke            everything tiny (CI, about a minute and a half)
  tools/bench/run_bench.py                    medium durations (a few minutes)
  tools/bench/run_bench.py --full             the durations of the targets (60 s real-time runs, ...)

Sections (--only raw,lockstep,realtime,scaling,order):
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
Every emulator run is sampled from /proc (peak RSS = VmHWM, CPU = utime + stime) per process.

Results: <out>/bench.json, <out>/bench.md (default out: results/<timestamp>/ in the repository).
As root the whole run happens inside a private network namespace (unshare -n), which the
UDP-only variant needs as much as the others. Nothing is left behind: processes are stopped,
shared-memory files of the run removed (tools/ncs clean-shm).
"""
import argparse
import csv
import datetime
import glob
import importlib.machinery
import importlib.util
import json
import math
import os
import statistics
import platform
import shutil
import signal
import subprocess
import sys
import threading
import time

ROOT = os.environ.get("NCS_ROOT") or os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PYTHON = "/usr/bin/python3"

# Durations per mode. Lockstep durations are simulated seconds (T = 10 ms: 100 steps per second).
MODES = {
    "smoke": dict(pp_samples=2000, pp_warmup=200, ring_samples=1000, ring_warmup=100, chain_s=2.0, chain_warmup_s=0.3,
                  lockstep_s=3.0, realtime_s=2.0, scaling_lockstep_s=1.0, scaling_realtime_s=1.5, order_s=1.0,
                  scaling=[1, 4, 16, 64], scaling_realtime=[1, 4, 16], udp_emulator=False, per_role_1=False),
    "quick": dict(pp_samples=20000, pp_warmup=1000, ring_samples=10000, ring_warmup=500, chain_s=10.0, chain_warmup_s=1.0,
                  lockstep_s=60.0, realtime_s=10.0, scaling_lockstep_s=10.0, scaling_realtime_s=10.0, order_s=10.0,
                  scaling=[1, 4, 16, 64], scaling_realtime=[1, 4, 16, 64], udp_emulator=True, per_role_1=True),
    "full": dict(pp_samples=100000, pp_warmup=2000, ring_samples=50000, ring_warmup=1000, chain_s=60.0, chain_warmup_s=1.0,
                 lockstep_s=200.0, realtime_s=60.0, scaling_lockstep_s=30.0, scaling_realtime_s=30.0, order_s=30.0,
                 scaling=[1, 4, 16, 64], scaling_realtime=[1, 4, 16, 64], udp_emulator=True, per_role_1=True),
}
SECTIONS = ["raw", "lockstep", "realtime", "scaling", "order"]
RING_HOPS = 6     # plant -> sensor -> uplink -> controller -> downlink -> actuator -> plant
CHAIN_HOPS = 4    # sensor -> uplink -> controller -> downlink -> actuator

TARGETS = {
    "per_hop_overhead_max_ratio": 1.25,
    "lockstep_throughput_min_ratio": 0.8,
    "realtime_1khz_p99_max_ratio": 1.25,
    "realtime_1khz_deadline_misses": 0,
    "scaling_p99_16_over_1_max": 2.0,
    "rss_mb_max": 30.0,
    "recording_on_off_min_ratio": 0.95,
}


T_START = time.time()


def log(msg):
    print(f"run_bench: [{time.time() - T_START:6.1f} s] {msg}", file=sys.stderr, flush=True)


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


# ---------------------------------------------------------------- statistics
def percentile(values, p):
    """As common/records.cpp: linear interpolation between closest ranks."""
    if not values:
        return None
    v = sorted(values)
    idx = p / 100.0 * (len(v) - 1)
    lo = int(math.floor(idx))
    hi = min(lo + 1, len(v) - 1)
    return v[lo] + (v[hi] - v[lo]) * (idx - lo)


def stats(values):
    if not values:
        return {"count": 0, "mean": None, "p50": None, "p90": None, "p99": None, "p999": None, "max": None, "min": None}
    return {"count": len(values), "mean": sum(values) / len(values), "p50": percentile(values, 50),
            "p90": percentile(values, 90), "p99": percentile(values, 99), "p999": percentile(values, 99.9),
            "max": max(values), "min": min(values)}


def ratio(a, b):
    if a is None or b is None or b == 0:
        return None
    return a / b


# ---------------------------------------------------------------- /proc sampling
CLK_TCK = os.sysconf("SC_CLK_TCK")


def boot_uptime():
    with open("/proc/uptime") as f:
        return float(f.read().split()[0])


def proc_info(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            s = f.read()
        rest = s[s.rindex(")") + 2:].split()
        ppid = int(rest[1])
        cpu = (int(rest[11]) + int(rest[12])) / CLK_TCK
        start = int(rest[19]) / CLK_TCK
        hwm = rss = anon = shmem = None
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    hwm = int(line.split()[1])
                elif line.startswith("VmRSS:"):
                    rss = int(line.split()[1])
                elif line.startswith("RssAnon:"):
                    anon = int(line.split()[1])
                elif line.startswith("RssShmem:"):
                    shmem = int(line.split()[1])
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            cmd = [a.decode(errors="replace") for a in f.read().split(b"\0") if a]
        return ppid, cpu, start, hwm, rss, cmd, anon, shmem
    except (OSError, ValueError, IndexError):
        return None


def role_of(cmd):
    exe = os.path.basename(cmd[0]) if cmd else "?"
    role = exe[4:] if exe.startswith("ncs-") else exe
    loop = "*"
    for i, a in enumerate(cmd):
        if a == "--role" and i + 1 < len(cmd):
            role = cmd[i + 1]
        if a == "--loop" and i + 1 < len(cmd):
            loop = cmd[i + 1] if loop == "*" else loop + "+"
    if role == "record":
        role = "recorder"
    return role, loop


class ProcSampler:
    """Samples every ncs-* child of this process (the launcher's processes) from /proc."""

    def __init__(self, interval=0.25, nudge_after=5.0):
        self.interval, self.seen, self.stop_flag = interval, {}, threading.Event()
        self.me = os.getpid()
        self.thread = threading.Thread(target=self.loop, daemon=True)
        self.nudge_after, self.idle_since, self.nudged = nudge_after, None, None

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *a):
        self.stop_flag.set()
        self.thread.join()

    def sample(self):
        now = boot_uptime()
        for d in os.listdir("/proc"):
            if not d.isdigit():
                continue
            info = proc_info(int(d))
            if not info or info[0] != self.me:
                continue
            ppid, cpu, start, hwm, rss, cmd, anon, shmem = info
            if not cmd or not os.path.basename(cmd[0]).startswith("ncs-") or os.path.basename(cmd[0]) == "ncs-check":
                continue
            e = self.seen.setdefault(int(d), {"cmd": cmd, "start": start, "cpu": 0.0, "hwm_kb": 0, "rss_kb": 0, "anon_kb": 0,
                                              "shmem_kb": 0, "last": now})
            e["anon_kb"] = max(e["anon_kb"], anon or 0)
            e["shmem_kb"] = max(e["shmem_kb"], shmem or 0)
            e["cpu"], e["last"] = cpu, now
            e["hwm_kb"] = max(e["hwm_kb"], hwm or 0)
            e["rss_kb"] = max(e["rss_kb"], rss or 0)
            e["alive_at"] = now
        self.check_recorder(now)

    def check_recorder(self, now):
        """The recorder ends 5 s after the plant's DONE heartbeat at the latest; when that heartbeat
        is lost (docs/BENCHMARKS.md) it waits for the launcher's SIGTERM after 30 s. Once every
        plant and middle process has exited, give it the same 5 s, then SIGUSR2 it ("the run is
        over": it writes everything and exits 0; SIGTERM before its loops ended is a failure)."""
        if self.nudged or not self.nudge_after:
            return
        alive = {pid: e for pid, e in self.seen.items() if e.get("alive_at") == now}
        roles = {pid: role_of(e["cmd"])[0] for pid, e in self.seen.items()}
        plants = [pid for pid, r in roles.items() if r in ("plant", "bridge")]
        rec = [pid for pid in alive if roles[pid] == "recorder"]
        others = [pid for pid in alive if roles[pid] != "recorder"]
        if not plants or others or not rec:
            self.idle_since = None
            return
        self.idle_since = self.idle_since or now
        if now - self.idle_since >= self.nudge_after:
            try:
                os.kill(rec[0], signal.SIGUSR2)
                self.nudged = {"pid": rec[0], "after_s": now - self.idle_since}
            except OSError:
                pass

    def loop(self):
        while not self.stop_flag.is_set():
            self.sample()
            self.stop_flag.wait(self.interval)

    def domains(self):
        out = set()
        for e in self.seen.values():
            c = e["cmd"]
            for i, a in enumerate(c[:-1]):
                if a == "--domain" and c[i + 1].isdigit():
                    out.add(int(c[i + 1]))
        return out

    def report(self):
        out = []
        for pid, e in sorted(self.seen.items()):
            role, loop = role_of(e["cmd"])
            life = max(1e-6, e["last"] - e["start"])
            out.append({"pid": pid, "role": role, "loop": loop, "peak_rss_mb": e["hwm_kb"] / 1024.0,
                        "peak_private_mb": e["anon_kb"] / 1024.0, "peak_shared_memory_mb": e["shmem_kb"] / 1024.0,
                        "cpu_s": e["cpu"], "cpu_pct": 100.0 * e["cpu"] / life, "seconds": life})
        return out


def resource_summary(procs):
    if not procs:
        return {"processes": 0}
    worst = max(procs, key=lambda p: p["peak_rss_mb"])
    by_role = {}
    for p in procs:
        r = by_role.setdefault(p["role"], {"processes": 0, "peak_rss_mb": 0.0, "cpu_pct_mean": 0.0})
        r["processes"] += 1
        r["peak_rss_mb"] = max(r["peak_rss_mb"], p["peak_rss_mb"])
        r["cpu_pct_mean"] += p["cpu_pct"]
    for r in by_role.values():
        r["cpu_pct_mean"] /= r["processes"]
    return {"processes": len(procs), "max_peak_rss_mb": worst["peak_rss_mb"], "max_rss_role": worst["role"],
            "max_peak_private_mb": max(p.get("peak_private_mb", 0.0) for p in procs),
            "max_peak_shared_memory_mb": max(p.get("peak_shared_memory_mb", 0.0) for p in procs),
            "total_cpu_pct": sum(p["cpu_pct"] for p in procs), "by_role": by_role}


# ---------------------------------------------------------------- runners
class Bench:
    def __init__(self, args, out):
        self.args, self.out = args, out
        self.m = MODES[args.mode]
        self.build = os.path.abspath(args.build)
        self.bin = os.path.join(self.build, "bin")
        os.environ["NCS_BUILD_DIR"] = self.build
        self.ncs = self.load_launcher()
        self.results = {}
        self.errors = []
        self.nudges = {}
        self.domains = set()
        self.retries = []
        self.stopping = False

    def load_launcher(self):
        path = os.path.join(ROOT, "tools", "ncs")
        loader = importlib.machinery.SourceFileLoader("ncs_launcher", path)
        spec = importlib.util.spec_from_loader("ncs_launcher", loader)
        mod = importlib.util.module_from_spec(spec)
        loader.exec_module(mod)
        return mod

    def exe(self, name):
        p = os.path.join(self.bin, name)
        if not os.access(p, os.X_OK):
            raise SystemExit(f"run_bench: {p} missing: build it (cmake --build {self.build} --target {name})")
        return p

    # ---- raw floor
    def pingpong(self, name, mode, extra, probe=False):
        """One ncs-bench-pingpong run. probe: a run expected to fail (recorded, not an error)."""
        path = os.path.join(self.out, "raw", name + ".json")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        if os.path.exists(path):
            os.remove(path)
        cmd = [self.exe("ncs-bench-pingpong"), "--mode", mode, "--json", path, "--quiet"] + [str(x) for x in extra]
        log(f"raw {name}: {' '.join(cmd[1:])}")
        t0 = time.time()
        for attempt in (1, 2):
            p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=900,
                               preexec_fn=self.ncs._child_setup)  # dies with this driver (PR_SET_PDEATHSIG)
            if (p.returncode == 0 and os.path.exists(path)) or probe or attempt == 2 or self.stopping:
                break
            why = (f"killed by signal {-p.returncode} from outside the benchmark" if p.returncode < 0
                   else f"exit {p.returncode}: {p.stderr.strip()[-400:]}")
            self.retries.append({"run": name, "first_attempt": why})
            log(f"raw {name}: {why}; running it once more")
        err = p.stderr.strip()[-600:]
        if p.returncode != 0 or not os.path.exists(path):
            if probe:
                return {"probe": True, "failed": True, "error": err, "seconds": time.time() - t0, "args": cmd[1:]}
            self.errors.append(f"raw {name}: exit {p.returncode}: {err}")
            log(self.errors[-1])
            return None
        with open(path) as f:
            r = json.load(f)
        self.domains.add(r.get("domain", -1))
        r["wall_seconds"] = time.time() - t0
        log(f"raw {name}: {r['wall_seconds']:.1f} s")
        if probe:
            r.update({"probe": True, "failed": False})
        return r

    def section_raw(self):
        m = self.m
        pp = ["--samples", m["pp_samples"], "--warmup", m["pp_warmup"]]
        ring = ["--hops", RING_HOPS, "--samples", m["ring_samples"], "--warmup", m["ring_warmup"]]
        udp = ["--shm", 0, "--data-sharing", 0]
        res = {}
        # Lockstep QoS (KEEP_ALL, max 256) only works with data-sharing: without it a writer that
        # publishes from the listener blocks on its full history (see the probe below).
        res["pingpong_shm"] = self.pingpong("pingpong_shm", "pingpong", pp)
        res["pingpong_shm_realtime_qos"] = self.pingpong("pingpong_shm_realtime_qos", "pingpong", pp + ["--qos", "realtime"])
        res["pingpong_shm_no_datasharing"] = self.pingpong("pingpong_shm_no_datasharing", "pingpong",
                                                           pp + ["--data-sharing", 0, "--qos", "realtime"])
        res["pingpong_udp"] = self.pingpong("pingpong_udp", "pingpong", pp + udp + ["--qos", "realtime"])
        res["ring6_shm"] = self.pingpong("ring6_shm", "ring", ring)
        res["ring6_shm_realtime_qos"] = self.pingpong("ring6_shm_realtime_qos", "ring", ring + ["--qos", "realtime"])
        res["ring6_udp"] = self.pingpong("ring6_udp", "ring", ring + udp + ["--qos", "realtime"])
        # The same ring with one more process reading every hop, as ncs-record does in the emulator.
        res["ring6_shm_observer"] = self.pingpong("ring6_shm_observer", "ring", ring + ["--observer", 1])
        # ... and with that reader taking batches every 20 ms instead of a listener per sample.
        res["ring6_shm_observer_polled"] = self.pingpong("ring6_shm_observer_polled", "ring", ring + ["--observer", 2])
        for hz in (1000, 100):
            res[f"chain4_{hz}hz"] = self.pingpong(f"chain4_{hz}hz", "chain", [
                "--hops", CHAIN_HOPS, "--rate", hz, "--duration", m["chain_s"], "--warmup", max(1, int(hz * m["chain_warmup_s"]))])
        res["chain4_1000hz_observer"] = self.pingpong("chain4_1000hz_observer", "chain", [
            "--hops", CHAIN_HOPS, "--rate", 1000, "--duration", m["chain_s"], "--warmup", int(1000 * m["chain_warmup_s"]),
            "--observer", 1])
        if m["udp_emulator"]:
            res["chain4_1000hz_udp"] = self.pingpong("chain4_1000hz_udp", "chain", [
                "--hops", CHAIN_HOPS, "--rate", 1000, "--duration", m["chain_s"], "--warmup", int(1000 * m["chain_warmup_s"])] + udp)
        self.results["raw"] = res
        # The lockstep QoS without data-sharing: expected to stop after 256 samples (history full).
        if self.args.mode != "smoke":
            self.results.setdefault("probes", {})["raw_lockstep_qos_udp"] = self.pingpong(
                "probe_lockstep_qos_udp", "pingpong", ["--samples", 400, "--warmup", 0] + udp, probe=True)

    # ---- emulator runs
    @staticmethod
    def plant_rate(d):
        """Steps/s the plant reports at the end of a lockstep run (logs/plant*.log)."""
        import re
        for lf in glob.glob(os.path.join(d, "logs", "plant*.log")):
            with open(lf, errors="replace") as fl:
                m = re.search(r"lockstep: (\d+) steps in ([0-9.]+) s", fl.read())
            if m and float(m.group(2)) > 0:
                return int(m.group(1)) / float(m.group(2))
        return None

    def emulate(self, name, scenario, sets, probe=False, no_summary=False):
        """One run through the launcher's run_scenario (what `tools/ncs run ... --no-plot --quiet` does
        after its build check), sampled from /proc. Returns (summary, run dir, resources) or None."""
        d = os.path.join(self.out, "runs", name)
        if os.path.exists(d):
            shutil.rmtree(d)
        # The benchmark measures timing; a real-time recorder starved of CPU (SCHED_FIFO stages,
        # 16+ loops) loses records, which is counted and reported, not a failed measurement.
        sets = list(sets) + ["recording.allow_loss=true"]
        log(f"emulator {name}: {os.path.relpath(scenario, ROOT)} " + " ".join(f"--set {s}" for s in sets))
        for attempt in (1, 2):
            t0, m0 = time.time(), time.monotonic_ns()
            with ProcSampler(0.25, nudge_after=1.0) as sampler:
                code, summary = self.ncs.run_scenario(scenario, sets, d, quiet=True, plot=False, label=f"bench {name}")
            wall, m1 = time.time() - t0, time.monotonic_ns()
            if (code == 0 and (summary or no_summary)) or probe or attempt == 2 or self.stopping:
                break
            # A failed run is run once more (and listed in bench.json under `retried`): 130 is a
            # SIGINT/SIGTERM this driver did not send (another user's cleanup on a shared
            # machine); anything else is the emulator failing, which the first attempt's logs show.
            why = "interrupted by a signal from outside the benchmark" if code == 130 else \
                f"launcher exit {code}: " + self.error_lines(d)
            self.retries.append({"run": name, "first_attempt": why})
            log(f"emulator {name}: {why}; running it once more")
            keep = d + ".failed"
            shutil.rmtree(keep, ignore_errors=True)
            shutil.move(d, keep)
        phases = self.phases(d, m0, m1)
        procs = sampler.report()
        self.domains |= sampler.domains()
        log(f"emulator {name}: launcher returned {code} after {wall:.1f} s")
        if sampler.nudged:
            log(f"emulator {name}: the recorder was still waiting {sampler.nudged['after_s']:.1f} s after every other "
                f"process had exited (plant DONE heartbeat lost): sent it SIGUSR2")
        if probe:
            samples = summary["loops"][0]["samples"] if summary else None
            why = ""
            for lf in sorted(os.listdir(os.path.join(d, "logs"))) if os.path.isdir(os.path.join(d, "logs")) else []:
                with open(os.path.join(d, "logs", lf), errors="replace") as fl:
                    for line in fl:
                        if "[error]" in line:
                            why += f"{lf}: {line.strip()}; "
            return {"probe": True, "failed": code != 0, "launcher_exit": code, "samples_recorded": samples,
                    "errors": why[:1000], "seconds": wall}
        if code != 0 or not (summary or no_summary):
            self.errors.append(f"emulator {name}: launcher exit {code} (logs in {d}/logs)")
            log(self.errors[-1])
            return None
        self.nudges[name] = sampler.nudged
        res = resource_summary(procs)
        res.update(phases)
        return {"summary": summary, "dir": d, "procs": procs, "resources": res, "launcher_wall_s": wall,
                "recorder_nudged": bool(sampler.nudged)}

    @staticmethod
    def error_lines(d):
        """The error lines of a run's process logs (what a failed run said)."""
        why = ""
        logs = os.path.join(d, "logs")
        for lf in sorted(os.listdir(logs)) if os.path.isdir(logs) else []:
            with open(os.path.join(logs, lf), errors="replace") as fl:
                for line in fl:
                    if "[error]" in line or "Assertion" in line or "terminate called" in line or "what():" in line:
                        why += f"{lf}: {line.strip()[:240]}; "
        return why[:1200] or "no error line in the process logs"

    def phases(self, d, m0, m1):
        """Start-up (launch -> first state recorded), run (first -> last state) and shutdown
        (last state -> launcher done) from the recorder's receive times (CLOCK_MONOTONIC)."""
        first = last = None
        for st in glob.glob(os.path.join(d, "*", "state.csv")):
            with open(st, newline="") as f:
                rows = [int(r["recv_ns"]) for r in csv.DictReader(f) if int(r["recv_ns"]) > 0]
            if rows:
                first = rows[0] if first is None else min(first, rows[0])
                last = rows[-1] if last is None else max(last, rows[-1])
        if first is None:
            return {}
        return {"startup_s": (first - m0) * 1e-9, "run_s": (last - first) * 1e-9, "shutdown_s": (m1 - last) * 1e-9}

    @staticmethod
    def read_rows(path):
        with open(path, newline="") as f:
            return list(csv.DictReader(f))

    def loop_dirs(self, run):
        return [(l["name"], os.path.join(run["dir"], l["name"])) for l in run["summary"]["loops"]]

    def lockstep_rate(self, loop_dir):
        """Steps/s of one loop: the plant's k over the recorder's receive time of state k."""
        rows = self.read_rows(os.path.join(loop_dir, "state.csv"))
        rows = [(int(r["k"]), int(r["recv_ns"])) for r in rows if int(r["recv_ns"]) > 0]
        if len(rows) < 2:
            return None, 0
        (k0, t0), (k1, t1) = rows[0], rows[-1]
        return (k1 - k0) / ((t1 - t0) * 1e-9) if t1 > t0 else None, k1 - k0

    def latencies(self, loop_dir):
        rows = self.read_rows(os.path.join(loop_dir, "input.csv"))
        out = []
        for r in rows:
            s, p = int(r["sensor_ns"]), int(r["send_ns"])
            if s > 0 and p > s:
                out.append((p - s) * 1e-3)
        return out

    def step_times(self, loop_dir):
        rows = self.read_rows(os.path.join(loop_dir, "telemetry.csv"))
        return [float(r["step_ns"]) * 1e-3 for r in rows if float(r["step_ns"]) > 0]

    def drop_csv(self, run):
        if self.args.keep_csv:
            return
        for _, d in self.loop_dirs(run):
            shutil.rmtree(d, ignore_errors=True)

    def compute(self, name, scenario, sets):
        """ncs-bench-compute: per-unit computation time of one sample, no middleware."""
        path = os.path.join(self.out, "raw", f"compute_{name}.json")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        cmd = [self.exe("ncs-bench-compute"), scenario, "--json", path, "--quiet", "--steps", "5000"] + [
            x for s in sets for x in ("--set", s)]
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if p.returncode != 0:
            self.errors.append(f"ncs-bench-compute {name}: {p.stderr.strip()}")
            return None
        with open(path) as f:
            return json.load(f)["us"]

    def sim(self, scenario, sets):
        d = os.path.join(self.out, "runs", "ncs-sim")
        os.makedirs(d, exist_ok=True)
        cmd = [self.exe("ncs-sim"), scenario, "--out", d, "--quiet"] + [x for s in sets for x in ("--set", s)]
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if p.returncode != 0:
            self.errors.append(f"ncs-sim: {p.stderr.strip()}")
            return None
        with open(os.path.join(d, "summary.json")) as f:
            s = json.load(f)
        samples = s["loops"][0]["samples"]
        shutil.rmtree(os.path.join(d, s["loops"][0]["name"]), ignore_errors=True)
        return {"samples": samples, "wall_seconds": s["wall_seconds"],
                "steps_per_s": samples / s["wall_seconds"] if s["wall_seconds"] > 0 else None}

    def section_lockstep(self):
        scen = os.path.join(ROOT, "scenarios", "section5.yaml")
        sets = [f"clock.duration={self.m['lockstep_s']}"]
        res = {}
        # The raw ring right before and right after the emulator: the machine is shared, so the
        # ratio compares figures taken minutes, not tens of minutes, apart.
        ring = ["--hops", RING_HOPS, "--samples", max(500, self.m["ring_samples"] // 2), "--warmup", self.m["ring_warmup"]]
        before = self.pingpong("bracket_ring6_before", "ring", ring)
        run = self.emulate("lockstep_section5", scen, sets)
        after = self.pingpong("bracket_ring6_after", "ring", ring)
        res["baseline_ring6"] = bracket(before, after, "steps_per_s")
        if run:
            (name, d), = self.loop_dirs(run)
            rate, steps = self.lockstep_rate(d)
            L = run["summary"]["loops"][0]
            res["shm"] = {"steps_per_s": rate, "steps": steps, "per_hop_us": 1e6 / rate / RING_HOPS if rate else None,
                          "latency_us": L["latency_us"], "resources": run["resources"], "processes": run["procs"],
                          "final_error": L["final_error"], "recorder_wall_seconds": run["summary"]["wall_seconds"]}
            self.drop_csv(run)
        # Recording on against off: pairs of runs alternating on/off (the machine is shared and
        # run-to-run noise is ~10 %: the ratio is that of the medians), the plant's own steps/s
        # from its log. "on" is the default (recording.collect: local, the units write the
        # files); "observer" (the recorder reads every topic, the plant waits for its
        # acknowledgments, window 32) is measured in the same rounds. The recorder's peak RSS
        # (VmHWM) is that of the first recorded run.
        rounds = {"smoke": 1, "quick": 3, "full": 5}.get(self.args.mode, 3)
        rates = {"on": [], "off": [], "observer": []}
        first_on = run
        for i in range(rounds):
            on = run if i == 0 else self.emulate(f"lockstep_section5_on_{i}", scen, sets, no_summary=True)
            off = self.emulate(f"lockstep_section5_norecord_{i}", scen, sets + ["recording.enabled=false"], no_summary=True)
            obs = self.emulate(f"lockstep_section5_observer_{i}", scen, sets + ["recording.collect=observer"],
                               no_summary=True)
            for key, r in (("on", on), ("off", off), ("observer", obs)):
                rate = self.plant_rate(r["dir"]) if r else None
                if rate:
                    rates[key].append(rate)
        med = {k: (statistics.median(v) if v else None) for k, v in rates.items()}
        rec_rss = max((p["peak_rss_mb"] for p in first_on["procs"] if p["role"] == "recorder"),
                      default=None) if first_on else None
        res["recording_on_off"] = {"on_steps_per_s": med["on"], "off_steps_per_s": med["off"],
                                   "observer_steps_per_s": med["observer"], "ratio": ratio(med["on"], med["off"]),
                                   "observer_ratio": ratio(med["observer"], med["off"]), "rounds": rounds,
                                   "all_steps_per_s": rates,
                                   "target_min": TARGETS["recording_on_off_min_ratio"], "recorder_peak_rss_mb": rec_rss,
                                   "steps": int(round(float(self.m["lockstep_s"]) / 0.01))}
        log(f"lockstep recording on (local) {f(med['on'])} steps/s, off {f(med['off'])} steps/s, ratio "
            f"{f(ratio(med['on'], med['off']), '.3f')}; observer {f(med['observer'])} steps/s, ratio "
            f"{f(ratio(med['observer'], med['off']), '.3f')} (medians of {rounds}); recorder peak RSS {f(rec_rss)} MB")
        res["ncs_sim"] = self.sim(scen, sets)
        res["compute_us"] = self.compute("section5", scen, sets)
        self.results["lockstep"] = res
        # Lockstep without data-sharing (dds.data_sharing: false, or peers on another host): expected
        # to stop after 256 samples per writer (KEEP_ALL history, written from the listener).
        if self.m["udp_emulator"]:
            run = self.emulate("probe_lockstep_no_datasharing", scen, ["clock.duration=5.0", "dds.data_sharing=false"],
                               probe=True)
            self.results.setdefault("probes", {})["emulator_lockstep_no_datasharing"] = run

    def section_realtime(self):
        scen = os.path.join(ROOT, "scenarios", "section5_realtime.yaml")
        res = {}
        cases = [(100, "", [], []), (1000, "", [], [])]
        if os.geteuid() == 0:  # SCHED_FIFO for the loop's processes and for the raw chain's stages alike
            cases.append((1000, "_fifo", ["clock.realtime_priority=50"], ["--priority", 50]))
        if self.m["udp_emulator"]:
            cases.append((1000, "_udp", ["dds.shared_memory=false", "dds.data_sharing=false"], ["--shm", 0, "--data-sharing", 0]))
        for hz, suffix, extra, chain_extra in cases:
            sets = [f"clock.period={1.0 / hz}", f"clock.duration={self.m['realtime_s']}"] + extra
            chain = ["--hops", CHAIN_HOPS, "--rate", hz, "--duration", min(self.m["chain_s"], max(2.0, self.m["realtime_s"] / 3)),
                     "--warmup", max(1, int(hz * self.m["chain_warmup_s"]))] + chain_extra
            before = self.pingpong(f"bracket_chain4_{hz}hz{suffix}_before", "chain", chain)
            run = self.emulate(f"realtime_{hz}hz{suffix}", scen, sets)
            after = self.pingpong(f"bracket_chain4_{hz}hz{suffix}_after", "chain", chain)
            baseline = bracket(before, after, "latency_us", "per_hop_us")
            if not run:
                continue
            (name, d), = self.loop_dirs(run)
            lat = self.latencies(d)
            L = run["summary"]["loops"][0]
            st = stats(lat)
            res[f"{hz}hz{suffix}"] = {"rate_hz": hz, "duration_s": self.m["realtime_s"], "latency_us": st,
                              "per_hop_us": {k: (v / CHAIN_HOPS if isinstance(v, float) else v) for k, v in st.items()},
                              "deadline_misses": L["deadline_misses"], "actuator_timeouts": L["actuator_timeouts"],
                              "deadline_misses_by_role": {r: p["deadline_misses"] for r, p in L["processes"].items()},
                              "samples": len(lat), "expected_samples": int(hz * self.m["realtime_s"]),
                              "recorder_latency_us": L["latency_us"], "baseline_chain4": baseline,
                              "resources": run["resources"], "processes": run["procs"]}
            self.drop_csv(run)
        self.results["realtime"] = res

    def scaling_scenario(self, n):
        with open(os.path.join(ROOT, "scenarios", "bench_scaling.yaml")) as f:
            text = f.read()
        if "replicate: 4" not in text:
            raise SystemExit("run_bench: scenarios/bench_scaling.yaml lost its 'replicate: 4' line")
        path = os.path.join(self.out, "scenarios", f"bench_scaling_{n}.yaml")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, "w") as f:
            f.write(text.replace("replicate: 4", f"replicate: {n}"))
        return path

    def section_scaling(self):
        res = {"lockstep": {}, "realtime": {}}
        cases = [(n, "per-loop" if n <= 4 else "per-role") for n in self.m["scaling"]]
        if self.m["per_role_1"]:
            cases.insert(1, (1, "per-role"))
        for n, layout in cases:
            scen = self.scaling_scenario(n)
            key = f"{n}_{layout}"
            base = [f"dds.layout={layout}"]
            # Lockstep runs as fast as it can: N loops share the machine, so the simulated length
            # shrinks with N beyond 4 loops (same number of loop-steps as 4 loops).
            dur = max(0.3, round(self.m["scaling_lockstep_s"] * min(1.0, 4.0 / n), 1))
            run = self.emulate(f"scaling_lockstep_{key}", scen,
                               base + ["clock.mode=lockstep", f"clock.duration={dur}"])
            if run:
                rates = [self.lockstep_rate(d)[0] for _, d in self.loop_dirs(run)]
                rates = [r for r in rates if r]
                res["lockstep"][key] = {"loops": n, "layout": layout, "duration_s": dur, "steps_per_s_per_loop": stats(rates),
                                        "steps_per_s_total": sum(rates) if rates else None,
                                        "resources": run["resources"], "processes": run["procs"]}
                self.drop_csv(run)
            if n not in self.m["scaling_realtime"]:
                continue
            run = self.emulate(f"scaling_realtime_{key}", scen,
                               base + ["clock.mode=realtime", "clock.period=0.01", f"clock.duration={self.m['scaling_realtime_s']}"])
            if run:
                lat, p99s = [], []
                for _, d in self.loop_dirs(run):
                    l = self.latencies(d)
                    lat += l
                    if l:
                        p99s.append(percentile(l, 99))
                misses = sum(l["deadline_misses"] for l in run["summary"]["loops"])
                res["realtime"][key] = {"loops": n, "layout": layout, "duration_s": self.m["scaling_realtime_s"], "latency_us": stats(lat),
                                        "per_loop_p99_us": stats(p99s), "deadline_misses": misses,
                                        "actuator_timeouts": sum(l["actuator_timeouts"] for l in run["summary"]["loops"]),
                                        "resources": run["resources"], "processes": run["procs"]}
                self.drop_csv(run)
        self.results["scaling"] = res

    def section_order(self):
        scen = os.path.join(ROOT, "scenarios", "bench_order.yaml")
        res = {}
        for n in (2, 4, 8):
            x0 = "[" + ", ".join(["0.4"] + ["0.0"] * (n - 1)) + "]"
            c = "[" + ", ".join(["1.0"] * n) + "]"
            sets = [f"loops.0.plant.order={n}", f"loops.0.plant.x0={x0}", f"loops.0.controller.c={c}",
                    f"clock.duration={self.m['order_s']}"]
            comp = self.compute(f"order_n{n}", scen, sets)
            run = self.emulate(f"order_n{n}", scen, sets)
            if not run:
                continue
            (name, d), = self.loop_dirs(run)
            rate, _ = self.lockstep_rate(d)
            res[f"n{n}"] = {"n": n, "controller_step_us": stats(self.step_times(d)), "steps_per_s": rate,
                            "compute_us": comp, "final_error": run["summary"]["loops"][0]["final_error"],
                            "resources": run["resources"]}
            self.drop_csv(run)
        self.results["order"] = res

    # ---- comparison with the targets
    def targets(self):
        R, t = self.results, {}
        raw = R.get("raw", {})
        ring, chain1k = raw.get("ring6_shm") or {}, raw.get("chain4_1000hz") or {}
        chain100 = raw.get("chain4_100hz") or {}
        ls = (R.get("lockstep") or {}).get("shm") or {}
        rt = R.get("realtime") or {}
        rt1k, rt100 = rt.get("1000hz") or {}, rt.get("100hz") or {}

        def g(d, *path):
            for p in path:
                if not isinstance(d, dict) or d.get(p) is None:
                    return None
                d = d[p]
            return d

        # Baselines taken right around the emulator runs when present (same load), else the raw section's.
        bring = (R.get("lockstep") or {}).get("baseline_ring6")
        if bring and bring.get("steps_per_s"):
            ring = dict(ring, steps_per_s=bring["steps_per_s"])
        for emu, key in ((rt1k, "chain1k"), (rt100, "chain100")):
            b = emu.get("baseline_chain4") if emu else None
            if b and b.get("latency_us"):
                if key == "chain1k":
                    chain1k = dict(chain1k, latency_us=b["latency_us"], per_hop_us=b["per_hop_us"], deadline_misses=b["deadline_misses"])
                else:
                    chain100 = dict(chain100, latency_us=b["latency_us"], per_hop_us=b["per_hop_us"], deadline_misses=b["deadline_misses"])
        ring_hop = 1e6 / ring["steps_per_s"] / RING_HOPS if ring.get("steps_per_s") else None
        t["lockstep_per_hop"] = {"emulator_us": ls.get("per_hop_us"), "raw_ring_us": ring_hop,
                                 "ratio": ratio(ls.get("per_hop_us"), ring_hop), "target_max": TARGETS["per_hop_overhead_max_ratio"]}
        for label, emu, base in (("realtime_1khz_per_hop", rt1k, chain1k), ("realtime_100hz_per_hop", rt100, chain100)):
            t[label] = {"emulator_p50_us": g(emu, "per_hop_us", "p50"), "raw_chain_p50_us": g(base, "per_hop_us", "p50"),
                        "ratio_p50": ratio(g(emu, "per_hop_us", "p50"), g(base, "per_hop_us", "p50")),
                        "emulator_p99_us": g(emu, "per_hop_us", "p99"), "raw_chain_p99_us": g(base, "per_hop_us", "p99"),
                        "ratio_p99": ratio(g(emu, "per_hop_us", "p99"), g(base, "per_hop_us", "p99")),
                        "target_max": TARGETS["per_hop_overhead_max_ratio"]}
        ringo = raw.get("ring6_shm_observer") or {}
        t["lockstep_per_hop"]["raw_ring_observer_us"] = 1e6 / ringo["steps_per_s"] / RING_HOPS if ringo.get("steps_per_s") else None
        t["lockstep_per_hop"]["ratio_to_ring_observer"] = ratio(ls.get("per_hop_us"), t["lockstep_per_hop"]["raw_ring_observer_us"])
        chaino = raw.get("chain4_1000hz_observer") or {}
        t["realtime_1khz_per_hop"]["raw_chain_observer_p99_us"] = g(chaino, "per_hop_us", "p99")
        t["realtime_1khz_per_hop"]["ratio_p99_to_chain_observer"] = ratio(g(rt1k, "per_hop_us", "p99"), g(chaino, "per_hop_us", "p99"))
        t["lockstep_throughput"] = {"emulator_steps_per_s": ls.get("steps_per_s"), "raw_ring_steps_per_s": ring.get("steps_per_s"),
                                    "raw_ring_observer_steps_per_s": ringo.get("steps_per_s"),
                                    "ratio_to_ring_observer": ratio(ls.get("steps_per_s"), ringo.get("steps_per_s")),
                                    "ratio": ratio(ls.get("steps_per_s"), ring.get("steps_per_s")),
                                    "target_min": TARGETS["lockstep_throughput_min_ratio"],
                                    "ncs_sim_steps_per_s": g(R, "lockstep", "ncs_sim", "steps_per_s"),
                                    "ratio_to_ncs_sim": ratio(ls.get("steps_per_s"), g(R, "lockstep", "ncs_sim", "steps_per_s"))}
        t["realtime_1khz_p99"] = {"emulator_p99_us": g(rt1k, "latency_us", "p99"), "raw_chain_p99_us": g(chain1k, "latency_us", "p99"),
                                  "ratio": ratio(g(rt1k, "latency_us", "p99"), g(chain1k, "latency_us", "p99")),
                                  "target_max": TARGETS["realtime_1khz_p99_max_ratio"],
                                  "deadline_misses": rt1k.get("deadline_misses"), "raw_chain_deadline_misses": chain1k.get("deadline_misses"),
                                  "duration_s": rt1k.get("duration_s"), "target_duration_s": 60.0}
        fifo = rt.get("1000hz_fifo")
        if fifo:
            fb = fifo.get("baseline_chain4") or {}
            t["realtime_1khz_p99_fifo"] = {
                "emulator_p99_us": g(fifo, "latency_us", "p99"), "raw_chain_p99_us": g(fb, "latency_us", "p99"),
                "ratio": ratio(g(fifo, "latency_us", "p99"), g(fb, "latency_us", "p99")),
                "target_max": TARGETS["realtime_1khz_p99_max_ratio"], "deadline_misses": fifo.get("deadline_misses"),
                "raw_chain_deadline_misses": fb.get("deadline_misses"), "duration_s": fifo.get("duration_s"),
                "target_duration_s": 60.0, "samples": fifo.get("samples"), "expected_samples": fifo.get("expected_samples")}
        sc = g(R, "scaling", "realtime") or {}
        p1, p16 = g(sc, "1_per-loop", "latency_us", "p99"), g(sc, "16_per-role", "latency_us", "p99")
        p1r = g(sc, "1_per-role", "latency_us", "p99")
        t["scaling_p99_16_over_1"] = {"p99_1_loop_us": p1, "p99_16_loops_us": p16, "ratio": ratio(p16, p1),
                                      "p99_1_loop_per_role_us": p1r, "ratio_same_layout": ratio(p16, p1r),
                                      "target_max": TARGETS["scaling_p99_16_over_1_max"]}
        ran64 = {m: g(R, "scaling", m, "64_per-role") is not None for m in ("lockstep", "realtime")}
        if 64 not in self.m["scaling_realtime"]:
            ran64["realtime"] = None  # not attempted (--smoke)
        t["scaling_64_loops"] = {"lockstep_ran": ran64["lockstep"], "realtime_ran": ran64["realtime"],
                                 "lockstep_steps_per_s_per_loop_p50": g(R, "scaling", "lockstep", "64_per-role", "steps_per_s_per_loop", "p50"),
                                 "realtime_p99_us": g(R, "scaling", "realtime", "64_per-role", "latency_us", "p99")}
        worst = None
        for sec in ("lockstep", "realtime"):
            for k, v in (R.get(sec) or {}).items():
                if isinstance(v, dict) and "resources" in v and v["resources"].get("processes"):
                    r = v["resources"]
                    if worst is None or r["max_peak_rss_mb"] > worst[0]:
                        worst = (r["max_peak_rss_mb"], r["max_rss_role"], f"{sec}/{k}")
        for mode in ("lockstep", "realtime"):
            for k, v in (g(R, "scaling", mode) or {}).items():
                r = v["resources"]
                if r.get("processes") and (worst is None or r["max_peak_rss_mb"] > worst[0]):
                    worst = (r["max_peak_rss_mb"], r["max_rss_role"], f"scaling/{mode}/{k}")
        raw_rss = [x["vm_hwm_kb"] / 1024.0 for v in raw.values() if v for x in v.get("resources", [])]
        priv = []
        for sec in ("lockstep", "realtime"):
            priv += [v["resources"].get("max_peak_private_mb") for v in (R.get(sec) or {}).values()
                     if isinstance(v, dict) and "resources" in v]
        for mode in ("lockstep", "realtime"):
            priv += [v["resources"].get("max_peak_private_mb") for v in (g(R, "scaling", mode) or {}).values()]
        priv = [x for x in priv if x is not None]
        t["rss_per_process"] = {"max_peak_rss_mb": worst[0] if worst else None, "role": worst[1] if worst else None,
                                "run": worst[2] if worst else None, "raw_max_peak_rss_mb": max(raw_rss) if raw_rss else None,
                                "max_peak_private_mb": max(priv) if priv else None,
                                "target_max_mb": TARGETS["rss_mb_max"]}
        for v in t.values():
            v["met"] = met(v)
        self.results["targets"] = t


def bracket(before, after, *keys):
    """Mean of the same baseline taken right before and right after a measurement."""
    runs = [r for r in (before, after) if r]
    if not runs:
        return None
    out = {"runs": len(runs)}
    for k in keys:
        vals = [r[k] for r in runs if r.get(k) is not None]
        if not vals:
            out[k] = None
        elif isinstance(vals[0], dict):
            out[k] = {q: (sum(v[q] for v in vals) / len(vals) if all(isinstance(v.get(q), (int, float)) for v in vals) else None)
                      for q in ("p50", "p90", "p99", "p999", "max", "mean")}
        else:
            out[k] = sum(vals) / len(vals)
    if "latency_us" in keys:
        out["deadline_misses"] = sum(r.get("deadline_misses", 0) for r in runs)
    return out


def met(v):
    if "target_min" in v:
        return None if v.get("ratio") is None else v["ratio"] >= v["target_min"]
    if "target_max_mb" in v:
        return None if v.get("max_peak_rss_mb") is None else v["max_peak_rss_mb"] < v["target_max_mb"]
    if "lockstep_ran" in v:
        return bool(v["lockstep_ran"]) and v["realtime_ran"] is not False
    if "target_max" in v:
        r = v.get("ratio", v.get("ratio_p99"))
        if r is None:
            return None
        ok = r <= v["target_max"]
        if "deadline_misses" in v:
            ok = ok and v["deadline_misses"] == 0
        return ok
    return None


def port_domain(name):
    """Domain of a Fast DDS shared-memory port file (fastrtps_port<N>[_el], sem.fastrtps_port<N>_mutex), else None."""
    import re
    m = re.match(r"^(?:sem\.)?fastrtps_port(\d+)", name)
    if not m:
        return None
    return (int(m.group(1)) - 7400) // 250


def cleanup_shm(b, before):
    """tools/ncs clean-shm (segments no live process maps), then the port files Fast DDS leaves
    behind for the domains this benchmark used, when no live process maps them."""
    b.ncs.clean_shm(0.0)
    try:
        now = set(os.listdir("/dev/shm"))
    except OSError:
        return
    used = b.ncs.used_shm_files()
    for name in sorted(now - before):
        d = port_domain(name)
        if d is None or d not in b.domains or name in used:
            continue
        try:
            os.remove(os.path.join("/dev/shm", name))
        except OSError:
            pass


def leftover_processes(bindir, since):
    """Processes of this benchmark still alive: our children, or binaries of our build started after `since`."""
    boot = time.time() - boot_uptime()
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) == os.getpid():
            continue
        info = proc_info(int(d))
        if not info or not info[5]:
            continue
        ppid, _, start, _, _, cmd = info[:6]
        ours = cmd[0].startswith(bindir + "/") and boot + start >= since - 1
        if ppid == os.getpid() or ours:
            out.append({"pid": int(d), "cmd": " ".join(cmd)[:200]})
    return out


# ---------------------------------------------------------------- machine info
def machine_info():
    cpu = "?"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass

    def ver(pkg):
        p = subprocess.run(["dpkg-query", "-W", "-f=${Version}", pkg], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        return p.stdout.strip() or None

    gxx = subprocess.run(["g++", "--version"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True).stdout.split("\n")[0]
    mem = None
    with open("/proc/meminfo") as f:
        for line in f:
            if line.startswith("MemTotal:"):
                mem = int(line.split()[1]) / 1024.0 / 1024.0
    return {"cpu_model": cpu, "cores": os.cpu_count(), "memory_gb": mem, "kernel": platform.release(),
            "hostname": platform.node(), "loadavg_start": os.getloadavg(),
            "versions": {"libfastrtps2.9": ver("libfastrtps2.9"), "libfastcdr1": ver("libfastcdr1"), "g++": ver("g++"),
                         "g++_version": gxx, "python3": platform.python_version()},
            "network_namespace": bool(os.environ.get("NCS_IN_NETNS")),
            "transport": "dds.transport loopback: data-sharing + shared memory + UDPv4 on 127.0.0.1 (emulator default); "
                         "udp variants: dds.shared_memory=false, dds.data_sharing=false"}


# ---------------------------------------------------------------- report
def f(x, spec=".1f"):
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "NO"
    return format(x, spec)


def markdown(R):
    o = []
    M = R["machine"]
    o.append(f"# Benchmark results ({R['mode']}, {R['started']})\n")
    o.append(f"Machine: {M['cpu_model']}, {M['cores']} cores, {f(M['memory_gb'])} GB, kernel {M['kernel']}; load average at start "
             f"{', '.join(f(x, '.2f') for x in M['loadavg_start'])}, at end {', '.join(f(x, '.2f') for x in R.get('loadavg_end', []))}.  ")
    v = M["versions"]
    o.append(f"Fast DDS (libfastrtps2.9) {v['libfastrtps2.9']}, Fast CDR {v['libfastcdr1']}, g++ {v['g++']}; "
             f"private network namespace: {'yes' if M['network_namespace'] else 'no'}; wall time {f(R.get('wall_seconds'), '.0f')} s.\n")
    raw = R.get("results", {}).get("raw") or {}
    if raw:
        o.append("## Raw floor (ncs-bench-pingpong)\n")
        o.append("| case | processes | transport | QoS | figure | p50 | p90 | p99 | p99.9 | max | rate |")
        o.append("|---|---|---|---|---|---|---|---|---|---|---|")
        for k, r in raw.items():
            if not r:
                o.append(f"| {k} | failed | | | | | | | | | |")
                continue
            if r["mode"] == "pingpong":
                s, fig, rate = r["one_hop_us"], "one hop = RTT/2 [us]", f"{f(r['round_trips_per_s'], '.0f')} RTT/s"
            elif r["mode"] == "ring":
                s, fig, rate = r["per_hop_us"], "per hop = step/6 [us]", f"{f(r['steps_per_s'], '.0f')} steps/s"
            else:
                s, fig = r["latency_us"], "source->sink, 4 hops [us]"
                rate = f"{f(r['rate_hz'], '.0f')} Hz, {r['deadline_misses']} misses, {f(r['lost'], '.0f')} lost"
            procs = f"{r['processes']} + observer" + (" (polled)" if r.get("observer") == 2 else "") if r.get("observer") else f"{r['processes']}"
            o.append(f"| {k} | {procs} | {r['transport']['label']} | {r['qos']} | {fig} | {f(s['p50'])} | {f(s['p90'])} | "
                     f"{f(s['p99'])} | {f(s['p999'])} | {f(s['max'])} | {rate} |")
        o.append("")
    ls = R.get("results", {}).get("lockstep") or {}
    if ls:
        o.append("## Lockstep throughput (Section V)\n")
        o.append("| run | steps/s | per hop [us] | max RSS [MB] | CPU total [%] |")
        o.append("|---|---|---|---|---|")
        for k in ("shm", "udp"):
            r = ls.get(k)
            if r:
                o.append(f"| emulator, {k} | {f(r['steps_per_s'], '.0f')} | {f(r['per_hop_us'])} | "
                         f"{f(r['resources'].get('max_peak_rss_mb'))} ({r['resources'].get('max_rss_role')}) | {f(r['resources'].get('total_cpu_pct'), '.0f')} |")
        bb = ls.get("baseline_ring6")
        if bb and bb.get("steps_per_s"):
            o.append(f"| raw 6-process ring right before/after the emulator (mean of {bb['runs']}) | {f(bb['steps_per_s'], '.0f')} | "
                     f"{f(1e6 / bb['steps_per_s'] / RING_HOPS)} | | |")
        if ls.get("ncs_sim"):
            o.append(f"| ncs-sim (one process, no DDS) | {f(ls['ncs_sim']['steps_per_s'], '.0f')} | | | |")
        if ls.get("compute_us"):
            c = ls["compute_us"]["sample_total"]
            o.append(f"| compute of one sample, all six units (ncs-bench-compute, p50) | | {f(c['p50'], '.2f')} us per sample | | |")
        for k in ("ring6_shm", "ring6_shm_observer", "ring6_shm_observer_polled", "ring6_udp"):
            r = raw.get(k)
            if r:
                obs = {1: " + observer", 2: " + polled observer"}.get(r.get("observer") or 0, "")
                o.append(f"| raw 6-process ring{obs}, {r['transport']['label']}, {r['qos']} QoS | {f(r['steps_per_s'], '.0f')} | "
                         f"{f(1e6 / r['steps_per_s'] / RING_HOPS)} | {f(max(x['vm_hwm_kb'] for x in r['resources']) / 1024)} | |")
        o.append("")
        oo = ls.get("recording_on_off")
        if oo:
            o.append(f"Recording on against off ({oo['steps']} steps, the plant's steps/s, medians of "
                     f"{oo.get('rounds', 1)} alternating rounds): on (units write the files) "
                     f"{f(oo['on_steps_per_s'], '.0f')}, off {f(oo['off_steps_per_s'], '.0f')}, ratio {f(oo['ratio'], '.3f')} "
                     f"(target >= {oo['target_min']}); observer {f(oo.get('observer_steps_per_s'), '.0f')}, ratio "
                     f"{f(oo.get('observer_ratio'), '.3f')}; recorder peak RSS {f(oo['recorder_peak_rss_mb'])} MB.\n")
    rt = R.get("results", {}).get("realtime") or {}
    if rt:
        o.append("## Real time (Section V, sensor-to-actuator latency, 4 hops)\n")
        o.append("| run | duration [s] | samples | p50 | p90 | p99 | p99.9 | max [us] | per-hop p50 / p99 [us] | deadline misses | actuator timeouts |")
        o.append("|---|---|---|---|---|---|---|---|---|---|---|")
        for k, r in rt.items():
            s, h = r["latency_us"], r["per_hop_us"]
            o.append(f"| emulator {k} | {f(r['duration_s'], '.0f')} | {s['count']} | {f(s['p50'])} | {f(s['p90'])} | {f(s['p99'])} | "
                     f"{f(s['p999'])} | {f(s['max'])} | {f(h['p50'])} / {f(h['p99'])} | {r['deadline_misses']} | {r['actuator_timeouts']} |")
            bb = r.get("baseline_chain4")
            if bb and bb.get("latency_us"):
                s, h = bb["latency_us"], bb["per_hop_us"]
                o.append(f"| raw 4-hop chain {k}, right before/after (mean of {bb['runs']}) | | | {f(s['p50'])} | {f(s['p90'])} | "
                         f"{f(s['p99'])} | {f(s['p999'])} | {f(s['max'])} | {f(h['p50'])} / {f(h['p99'])} | {bb['deadline_misses']} | |")
            base = raw.get(f"chain4_{k}")
            if base:
                s, h = base["latency_us"], base["per_hop_us"]
                o.append(f"| raw 4-hop chain {k} | {f(base['duration_s'], '.0f')} | {s['count']} | {f(s['p50'])} | {f(s['p90'])} | "
                         f"{f(s['p99'])} | {f(s['p999'])} | {f(s['max'])} | {f(h['p50'])} / {f(h['p99'])} | {base['deadline_misses']} | |")
        o.append("")
    sc = R.get("results", {}).get("scaling") or {}
    if sc:
        o.append("## Scaling (N copies of the loop)\n")
        o.append("| loops | layout | processes | lockstep steps/s per loop (p50, min) | total steps/s | RT 100 Hz p50 / p99 / max [us] | per-loop p99 max [us] | misses | max RSS (private) [MB] | CPU total [%] | start-up / shutdown [s] |")
        o.append("|---|---|---|---|---|---|---|---|---|---|---|")
        keys = list(dict.fromkeys(list(sc.get("lockstep", {}).keys()) + list(sc.get("realtime", {}).keys())))
        for k in keys:
            a, b = sc.get("lockstep", {}).get(k), sc.get("realtime", {}).get(k)
            any_ = a or b
            pr = any_["resources"].get("processes")
            rss = max([x["resources"].get("max_peak_rss_mb") or 0 for x in (a, b) if x] or [0])
            prv = max([x["resources"].get("max_peak_private_mb") or 0 for x in (a, b) if x] or [0])
            cpu = (b or a)["resources"].get("total_cpu_pct")
            sa = f"{f(a['steps_per_s_per_loop']['p50'], '.0f')}, {f(a['steps_per_s_per_loop']['min'], '.0f')}" if a else "failed"
            tot = f(a["steps_per_s_total"], ".0f") if a else ""
            sb = f"{f(b['latency_us']['p50'])} / {f(b['latency_us']['p99'])} / {f(b['latency_us']['max'])}" if b else "failed"
            o.append(f"| {any_['loops']} | {any_['layout']} | {pr} | {sa} | {tot} | {sb} | {f(b['per_loop_p99_us']['max']) if b else ''} | "
                     f"{b['deadline_misses'] if b else ''} | {f(rss)} ({f(prv)}) | {f(cpu, '.0f')} | "
                     f"{f(any_['resources'].get('startup_s'))} / {f(any_['resources'].get('shutdown_s'))} |")
        o.append("")
    od = R.get("results", {}).get("order") or {}
    if od:
        o.append("## Controller step time against the plant order (lockstep)\n")
        o.append("telemetry step_ns runs from the sample's arrival in the controller to after its command is published "
                 "(controller/controller_node.cpp); ncs-bench-compute times the law alone in a hot loop.\n")
        o.append("| n | steps | telemetry step_ns p50 [us] | p99 | max | law alone p50 [us] (as node / no alloc) | whole sample compute p50 [us] | loop steps/s |")
        o.append("|---|---|---|---|---|---|---|---|")
        for k, r in od.items():
            s = r["controller_step_us"]
            c = r.get("compute_us") or {}
            cn, ca, ct = (c.get(x, {}).get("p50") for x in ("controller_as_node", "controller_no_alloc", "sample_total"))
            o.append(f"| {r['n']} | {s['count']} | {f(s['p50'], '.2f')} | {f(s['p99'], '.2f')} | {f(s['max'], '.2f')} | "
                     f"{f(cn, '.2f')} / {f(ca, '.2f')} | {f(ct, '.2f')} | {f(r['steps_per_s'], '.0f')} |")
        o.append("")
    res = []
    for sec in ("lockstep", "realtime"):
        for k, v in (R.get("results", {}).get(sec) or {}).items():
            if isinstance(v, dict) and v.get("resources", {}).get("by_role"):
                res.append((f"{sec} {k}", v["resources"]))
    if res:
        o.append("## Resources per process (sampled from /proc: peak RSS = VmHWM, CPU = (utime+stime) / lifetime)\n")
        roles = ["plant", "sensor", "uplink", "controller", "downlink", "actuator", "recorder"]
        o.append("| run | " + " | ".join(roles) + " |")
        o.append("|---|" + "---|" * len(roles))
        for name, r in res:
            cells = []
            for role in roles:
                x = r["by_role"].get(role)
                cells.append(f"{f(x['peak_rss_mb'])} MB, {f(x['cpu_pct_mean'], '.0f')} %" if x else "")
            o.append(f"| {name} | " + " | ".join(cells) + " |")
        o.append("")
    T = R.get("results", {}).get("targets") or {}
    if T:
        o.append("## Targets\n")
        o.append("| target | measured | ratio | goal | met |")
        o.append("|---|---|---|---|---|")
        t = T.get("lockstep_per_hop", {})
        o.append(f"| per-hop overhead, lockstep | {f(t.get('emulator_us'))} us vs raw ring {f(t.get('raw_ring_us'))} us | {f(t.get('ratio'), '.2f')}x | <= 1.25x | {f(t.get('met'))} |")
        for k, label in (("realtime_1khz_per_hop", "1 kHz"), ("realtime_100hz_per_hop", "100 Hz")):
            t = T.get(k, {})
            o.append(f"| per-hop overhead, real time {label} (p50; p99) | {f(t.get('emulator_p50_us'))}; {f(t.get('emulator_p99_us'))} us vs raw chain "
                     f"{f(t.get('raw_chain_p50_us'))}; {f(t.get('raw_chain_p99_us'))} us | {f(t.get('ratio_p50'), '.2f')}x; {f(t.get('ratio_p99'), '.2f')}x | <= 1.25x | {f(t.get('met'))} |")
        t = T.get("lockstep_throughput", {})
        o.append(f"| lockstep throughput | {f(t.get('emulator_steps_per_s'), '.0f')} vs raw ring {f(t.get('raw_ring_steps_per_s'), '.0f')} steps/s "
                 f"(ring + observer {f(t.get('raw_ring_observer_steps_per_s'), '.0f')}: {f(t.get('ratio_to_ring_observer'), '.2f')}x; "
                 f"ncs-sim {f(t.get('ncs_sim_steps_per_s'), '.0f')}) | {f(t.get('ratio'), '.2f')}x | >= 0.8x | {f(t.get('met'))} |")
        t = T.get("realtime_1khz_p99", {})
        o.append(f"| 1 kHz p99, {f(t.get('duration_s'), '.0f')} s | {f(t.get('emulator_p99_us'))} us vs raw chain {f(t.get('raw_chain_p99_us'))} us, "
                 f"{t.get('deadline_misses')} deadline misses | {f(t.get('ratio'), '.2f')}x | <= 1.25x, 0 misses over 60 s | {f(t.get('met'))} |")
        t = T.get("realtime_1khz_p99_fifo")
        if t:
            o.append(f"| 1 kHz p99, {f(t.get('duration_s'), '.0f')} s, SCHED_FIFO 50 (both sides) | {f(t.get('emulator_p99_us'))} us vs raw chain "
                     f"{f(t.get('raw_chain_p99_us'))} us, {t.get('deadline_misses')} deadline misses | {f(t.get('ratio'), '.2f')}x | "
                     f"<= 1.25x, 0 misses over 60 s | {f(t.get('met'))} |")
        t = T.get("scaling_p99_16_over_1", {})
        o.append(f"| p99 at 16 loops / 1 loop (100 Hz) | {f(t.get('p99_16_loops_us'))} us / {f(t.get('p99_1_loop_us'))} us "
                 f"(1 loop per-role {f(t.get('p99_1_loop_per_role_us'))} us) | {f(t.get('ratio'), '.2f')}x (same layout {f(t.get('ratio_same_layout'), '.2f')}x) | < 2x | {f(t.get('met'))} |")
        t = T.get("scaling_64_loops", {})
        o.append(f"| 64 loops run | lockstep {f(t.get('lockstep_ran'))}, real time {f(t.get('realtime_ran')) if t.get('realtime_ran') is not None else 'not run'} | | runs | {f(t.get('met'))} |")
        t = T.get("rss_per_process", {})
        o.append(f"| RSS per process | max {f(t.get('max_peak_rss_mb'))} MB ({t.get('role')}, {t.get('run')}); largest private (RssAnon) "
                 f"of any process {f(t.get('max_peak_private_mb'))} MB, the rest is shared memory segments and libraries; raw stage {f(t.get('raw_max_peak_rss_mb'))} MB | | < 30 MB | {f(t.get('met'))} |")
        o.append("")
    pr = R.get("results", {}).get("probes") or {}
    if pr:
        o.append("## Probes (runs expected to fail: lockstep QoS without data-sharing)\n")
        for k, v in pr.items():
            if not v:
                continue
            what = v.get("error") or v.get("errors") or ""
            o.append(f"- {k}: {'failed as expected' if v.get('failed') else 'did NOT fail'} after {f(v.get('seconds'), '.1f')} s"
                     + (f", {v['samples_recorded']} samples recorded" if v.get("samples_recorded") is not None else "")
                     + (f": `{what.strip()[:300]}`" if what else ""))
        o.append("")
    if R.get("recorder_nudged"):
        o.append("## Recorder nudged\n")
        o.append("The recorder of these runs never saw the plant's DONE heartbeat and would have waited for the launcher's "
                 "SIGTERM after 30 s (run marked failed); the benchmark sent it SIGUSR2 (the run is over) 1 s after every other process had exited: "
                 + ", ".join(f"{k} ({v['after_s']:.1f} s)" for k, v in R["recorder_nudged"].items()) + ".\n")
    if R.get("retried"):
        o.append("## Retried runs (failed once, then ran again)\n")
        for r in R["retried"]:
            o.append(f"- {r['run']}: {r['first_attempt']}")
        o.append("")
    if R.get("errors"):
        o.append("## Errors\n")
        for e in R["errors"]:
            o.append(f"- {e}")
        o.append("")
    return "\n".join(o) + "\n"


# ---------------------------------------------------------------- main
def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--smoke", action="store_const", dest="mode", const="smoke", help="everything tiny (CI)")
    g.add_argument("--quick", action="store_const", dest="mode", const="quick", help="medium durations (default)")
    g.add_argument("--full", action="store_const", dest="mode", const="full", help="the durations of the targets")
    ap.add_argument("--out", help="output folder (default results/<timestamp>)")
    ap.add_argument("--build", default=os.environ.get("NCS_BUILD_DIR", os.path.join(ROOT, "build")), help="build folder (NCS_BUILD_DIR)")
    ap.add_argument("--only", help="comma-separated sections: " + ",".join(SECTIONS))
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
        if s not in SECTIONS:
            raise SystemExit(f"run_bench: --only: unknown section '{s}' (expected {', '.join(SECTIONS)})")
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
