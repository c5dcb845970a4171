"""Section `fidelity`: real time that keeps its timing, against the machine's own floor.

The floor is cyclictest (Debian rt-tests): the lateness of a thread waking every 1 ms, SCHED_FIFO
90 with locked memory (`cyclictest -p 90 -m -i 1000`) and SCHED_OTHER (`cyclictest -i 1000`), idle
and with `stress-ng --cpu 2` hogs, read from its histogram (`-q -h N --histfile`), in the same run
as the emulator. The emulator runs scenarios/section5_realtime.yaml at 100 Hz with 2 + 2 ms channel
delays (the reference measurement of the issue) and at 1 kHz, unprivileged (normal scheduling) and
privileged (clock.realtime_priority 50 + clock.lock_memory), and with one part of the real-time
setup changed at a time (no memory locking, CPU pinning, delivery anchoring off, no delivery lead):
what each buys.

Per run:
  excess    = realised sensor-to-actuator latency (input.csv send_ns - sensor_ns) minus the
              configured channel delays (uplink + downlink network.delay; network.jitter, when
              configured, is not subtracted: it is reported beside the figure)
  lateness  = send_ns - intended_ns of every row (the emulator's own timing block of summary.json,
              loops[i].timing; else from the intended_ns column of the CSV files; else "field missing")
  misses    = timing.late_samples (lateness above clock.timing_tolerance); deadline_misses of the
              summary beside it
  records   = rows per signal (summary.json loops[i].records) against round(duration / period) + 1
Every figure is also a ratio to the cyclictest floor of the same condition (the SCHED_FIFO floor for
privileged rows, the SCHED_OTHER one for unprivileged rows).

The hogs are a stress-ng process group of their own, started for one measurement and stopped
right after it (context manager, atexit and SIGHUP handler; PR_SET_PDEATHSIG on stress-ng, whose
workers die with it; --timeout as the last resort); that they ran is checked from /proc: every
worker alive and runnable at the end, each with CPU time over the measurement (HOG_WORKER_MIN_SHARE).
"""
import atexit
import csv
import math
import os
import shutil
import signal
import subprocess
import tempfile
import time

from .common import ROOT, log
from .stats import ratio, stats

SCENARIO = os.path.join(ROOT, "scenarios", "section5_realtime.yaml")
DELAY_S = 0.002            # per channel (uplink and downlink): 2 + 2 ms
HOGS = 2                   # stress-ng --cpu 2
# That the hogs ran: every worker alive and runnable (state R) at the end of the measurement and
# each with at least this share of one core over it. SCHED_FIFO rows at 1 kHz leave SCHED_OTHER
# hogs little on two cores (0.16 cores together seen with a test suite beside): the cores they
# got are reported, not required; a stopped or dead hog has none.
HOG_WORKER_MIN_SHARE = 0.02
PRIORITY = 50              # clock.realtime_priority of the privileged rows
CYCLIC_PRIORITY = 90       # cyclictest -p
HIST_US = 100000           # cyclictest -h: 1 us buckets up to 100 ms (beyond: overflow, bounded by its max)

# Durations [s] per mode: cyclictest, the 100 Hz runs, the 1 kHz runs.
DURATIONS = {"smoke": dict(floor_s=2.0, hz100_s=2.0, khz_s=2.0),
             "quick": dict(floor_s=20.0, hz100_s=20.0, khz_s=20.0),
             "full": dict(floor_s=20.0, hz100_s=20.0, khz_s=60.0)}

TARGETS = {
    "hogs_privileged_100hz": {"excess_p99_us": 250.0, "excess_p999_us": 1000.0},
    "idle_unprivileged_100hz": {"excess_p99_us": 1000.0},
    "khz_misses": 0,
    "khz_duration_s": 60.0,
}

SIGNALS = ("state", "measurement", "measurement_q", "command", "command_q", "input", "telemetry")

# The scenario fields the emulator is growing (clock.realtime_priority exists already).
# clock.cpus is a CPU list as taskset writes it ("1", "0-1"); the list form [1] is tried too.
NEW_FIELDS = {"clock.lock_memory": ["true"], "clock.cpus": ["1", "[1]"], "clock.anchoring": ["true"],
              "clock.timing_tolerance": ["0.001"], "clock.delivery_lead": ["0"]}


# ---------------------------------------------------------------- hogs
_LIVE_GROUPS = set()


def _kill_groups():
    for pgid in list(_LIVE_GROUPS):
        try:
            os.killpg(pgid, signal.SIGKILL)
        except OSError:
            pass
        _LIVE_GROUPS.discard(pgid)


atexit.register(_kill_groups)


def group_members(pgid):
    """[(pid, state, cpu ticks)] of the processes of process group pgid (from /proc)."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as fs:
                s = fs.read()
        except OSError:
            continue
        r = s[s.rindex(")") + 2:].split()
        if int(r[2]) == pgid:
            out.append((int(d), r[0], int(r[11]) + int(r[12])))
    return out


class Hogs:
    """`stress-ng --cpu N` in its own process group for the duration of a `with` block; n = 0: nothing.
    check() gives what they used since the start of the block (the proof that they ran)."""
    CLK = os.sysconf("SC_CLK_TCK")

    def __init__(self, n, timeout_s, child_setup=None):
        self.n, self.timeout_s, self.child_setup = n, timeout_s, child_setup
        self.p = None
        self.t0 = self.ticks0 = None
        self.left = []

    def __enter__(self):
        if not self.n:
            return self
        cmd = ["stress-ng", "--cpu", str(self.n), "--timeout", f"{int(math.ceil(self.timeout_s))}s", "--quiet"]
        self.p = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                  start_new_session=True, preexec_fn=self.child_setup)
        _LIVE_GROUPS.add(self.p.pid)
        self.old_hup = signal.signal(signal.SIGHUP, _raise_interrupt)
        deadline = time.time() + 5.0
        while time.time() < deadline and len(self.workers()) < self.n and self.p.poll() is None:
            time.sleep(0.05)
        time.sleep(0.5)  # the workers at full speed before the measurement starts
        self.t0, self.ticks0 = time.time(), {pid: t for pid, _, t in self.workers()}
        return self

    def workers(self):
        return [m for m in group_members(self.p.pid) if m[0] != self.p.pid] if self.p else []

    def check(self):
        """{'workers', 'cpu_cores', 'min_worker_share', 'ran'} over the block so far."""
        if not self.n:
            return None
        wall = max(1e-6, time.time() - self.t0)
        ws = self.workers()
        now = {pid: t for pid, _, t in ws}
        runnable = sum(1 for pid, st, _ in ws if st == "R" and pid in self.ticks0)
        shares = [(now[pid] - t0) / self.CLK / wall for pid, t0 in self.ticks0.items() if pid in now]
        cores = sum(shares)
        ran = len(shares) >= self.n and runnable >= self.n and min(shares or [0]) >= HOG_WORKER_MIN_SHARE
        if wall < 1.0 and len(shares) >= self.n:
            ran = None  # too short to judge from CPU ticks (a run that failed at once)
        return {"hogs": self.n, "workers": len(shares), "runnable": runnable, "cpu_cores": cores,
                "min_worker_share": min(shares) if shares else None,
                "seconds": wall, "ran": ran, "loadavg": list(os.getloadavg())}

    def __exit__(self, *exc):
        if not self.p:
            return False
        try:
            if self.p.poll() is None:
                os.killpg(self.p.pid, signal.SIGTERM)
                try:
                    self.p.wait(3.0)
                except subprocess.TimeoutExpired:
                    pass
            os.killpg(self.p.pid, signal.SIGKILL)
        except OSError:
            pass
        try:
            self.p.wait(3.0)
        except subprocess.TimeoutExpired:
            pass
        for _ in range(50):  # the workers (zombies reaped by init once stress-ng is gone)
            self.left = [m for m in group_members(self.p.pid) if m[1] != "Z"]
            if not self.left:
                break
            time.sleep(0.1)
        _LIVE_GROUPS.discard(self.p.pid)
        signal.signal(signal.SIGHUP, self.old_hup)
        return False


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt()


# ---------------------------------------------------------------- cyclictest
def parse_histogram(text):
    """cyclictest's histogram (-h N, one thread): {bucket_us: count}, total, overflows, min/avg/max."""
    hist, meta = {}, {}
    for line in text.splitlines():
        if line.startswith("#"):
            if ":" in line:
                k, v = line[1:].split(":", 1)
                v = v.split()
                if v and v[0].lstrip("-").isdigit():
                    meta[k.strip()] = int(v[0])
            continue
        parts = line.split()
        if len(parts) >= 2 and parts[0].isdigit() and parts[1].isdigit():
            c = int(parts[1])
            if c:
                hist[int(parts[0])] = c
    return hist, meta


def histogram_stats(hist, meta):
    """p50/p99/p99.9 (1 us buckets: the bucket of the sample of that rank, nearest rank), max from
    cyclictest's own maximum; a percentile in the overflow is bounded by that maximum and flagged."""
    over = meta.get("Histogram Overflows", 0)
    count = sum(hist.values()) + over
    out = {"count": count, "min": meta.get("Min Latencies"), "mean": meta.get("Avg Latencies"),
           "max": meta.get("Max Latencies"), "overflows": over, "overflow_percentiles": []}
    keys = sorted(hist)
    for name, q in (("p50", 50.0), ("p90", 90.0), ("p99", 99.0), ("p999", 99.9)):
        if not count:
            out[name] = None
            continue
        rank = max(1, int(math.ceil(q / 100.0 * count)))
        acc, val = 0, None
        for k in keys:
            acc += hist[k]
            if acc >= rank:
                val = float(k)
                break
        if val is None:
            val = float(out["max"]) if out["max"] is not None else None
            out["overflow_percentiles"].append(name)
        out[name] = val
    if out["max"] is not None:
        out["max"] = float(out["max"])
    return out


# ---------------------------------------------------------------- the emulator's figures
def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def configured_delays(run_dir):
    """Uplink + downlink network.delay and network.jitter of the first loop of the resolved scenario."""
    import yaml
    with open(os.path.join(run_dir, "scenario.resolved.yaml")) as f:
        s = yaml.safe_load(f)
    loop = s["loops"][0]
    d = j = 0.0
    for ch in ("uplink", "downlink"):
        net = (loop.get(ch) or {}).get("network") or {}
        d += float(net.get("delay", 0.0) or 0.0)
        j += float(net.get("jitter", 0.0) or 0.0)
    clock = s.get("clock") or {}
    return d, j, clock


def excess_us(loop_dir, delay_s):
    lat = []
    for r in _rows(os.path.join(loop_dir, "input.csv")):
        s, p = int(r["sensor_ns"]), int(r["send_ns"])
        if s > 0 and p > s:
            lat.append((p - s) * 1e-3 - delay_s * 1e6)
    return lat


def csv_lateness(loop_dir, tolerance_us):
    """Lateness send_ns - intended_ns of every row of every signal file with an intended_ns column;
    None when no file has it (the emulator of this build does not write it)."""
    per, every = {}, []
    for sig in SIGNALS:
        p = os.path.join(loop_dir, sig + ".csv")
        if not os.path.exists(p):
            continue
        with open(p, newline="") as f:
            rd = csv.DictReader(f)
            if not rd.fieldnames or "intended_ns" not in rd.fieldnames or "send_ns" not in rd.fieldnames:
                continue
            vals = []
            for r in rd:
                i, s = int(r["intended_ns"] or 0), int(r["send_ns"] or 0)
                if i > 0 and s > 0:
                    vals.append((s - i) * 1e-3)
        per[sig] = vals
        every += vals
    if not per:
        return None
    def block(v):
        st = stats(v)
        return {"lateness_p50_us": st["p50"], "lateness_p99_us": st["p99"], "lateness_p999_us": st["p999"],
                "lateness_max_us": st["max"], "samples": len(v),
                "late_samples": sum(1 for x in v if tolerance_us is not None and x > tolerance_us) if tolerance_us is not None else None}
    out = block(every)
    out.update({"source": "csv intended_ns", "tolerance_us": tolerance_us, "signals": {k: block(v) for k, v in per.items()}})
    return out


def lateness_of(timing):
    """The lateness percentiles of a timing block as a stats-like dict."""
    if not timing:
        return None
    return {"p50": timing.get("lateness_p50_us"), "p99": timing.get("lateness_p99_us"),
            "p999": timing.get("lateness_p999_us"), "max": timing.get("lateness_max_us"), "count": timing.get("samples")}


# ---------------------------------------------------------------- the section
class FidelityMixin:
    def fidelity_accepts(self, field, value):
        """Whether ncs-check of this build accepts `field=value` on the scenario (the fields being built)."""
        with tempfile.TemporaryDirectory(prefix="bench-fidelity-") as tmp:
            p = subprocess.run([self.exe("ncs-check"), SCENARIO, "--resolved", os.path.join(tmp, "r.yaml"), "--set",
                                f"{field}={value}"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        return p.returncode == 0, p.stderr.strip()[-300:]

    def cyclictest(self, name, fifo, hogs, seconds):
        path = os.path.join(self.out, "fidelity", f"cyclictest_{name}.hist")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        cmd = ["cyclictest"] + (["-p", str(CYCLIC_PRIORITY), "-m"] if fifo else []) + [
            "-i", "1000", "-D", f"{seconds:g}", "-q", "-h", str(HIST_US), f"--histfile={path}"]
        log(f"fidelity cyclictest {name}: {' '.join(cmd)}" + (f" with stress-ng --cpu {hogs}" if hogs else ""))
        with Hogs(hogs, seconds + 60, self.ncs._child_setup) as h:
            p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                 preexec_fn=self.ncs._child_setup)
            try:
                _, err = p.communicate(timeout=seconds + 60)
            finally:
                if p.poll() is None:
                    p.kill()
                    p.wait()
                # cyclictest's status segment, /dev/shm/cyclictest<pid>: removed on a clean exit, not on a kill
                try:
                    os.remove(f"/dev/shm/cyclictest{p.pid}")
                except OSError:
                    pass
            hog = h.check()
        res = {"command": " ".join(cmd[:-1]), "policy": "SCHED_FIFO 90" if fifo else "SCHED_OTHER",
               "hogs": hogs, "hog_check": hog, "hogs_left": [m[0] for m in h.left], "seconds": seconds,
               "loadavg_end": list(os.getloadavg())}
        if p.returncode != 0 or not os.path.exists(path):
            res["error"] = f"exit {p.returncode}: {err.strip()[-300:]}"
            self.errors.append(f"fidelity cyclictest {name}: {res['error']}")
            log(self.errors[-1])
            return res
        with open(path) as fh:
            hist, meta = parse_histogram(fh.read())
        res["latency_us"] = histogram_stats(hist, meta)
        res["histogram_us"] = {str(k): v for k, v in sorted(hist.items())}
        os.remove(path)  # the histogram is kept in bench.json (non-zero buckets only)
        self.fidelity_check_hogs(f"cyclictest {name}", res)
        s = res["latency_us"]
        log(f"fidelity cyclictest {name}: p50 {s['p50']} p99 {s['p99']} p99.9 {s['p999']} max {s['max']} us "
            f"({s['count']} wake-ups)" + (f"; hogs {hog['cpu_cores']:.2f} cores" if hog else ""))
        return res

    def fidelity_check_hogs(self, what, res):
        hog = res.get("hog_check")
        if hog is not None and hog["ran"] is False:
            res["invalid"] = (f"the {hog['hogs']} hogs were not running: {hog['workers']} workers, {hog['runnable']} runnable, "
                              f"{hog['cpu_cores']:.2f} cores over {hog['seconds']:.1f} s (least {hog['min_worker_share']})")
            self.errors.append(f"fidelity {what}: {res['invalid']}")
            log(self.errors[-1])
        if res.get("hogs_left"):
            self.errors.append(f"fidelity {what}: stress-ng processes left after the stop: {res['hogs_left']}")
            log(self.errors[-1])

    def fidelity_emulate(self, row, hz, seconds, hogs, sets):
        name = f"fidelity_{row}"
        base = [f"clock.period={1.0 / hz:g}", f"clock.duration={seconds:g}",
                f"loops.*.uplink.network.delay={DELAY_S:g}", f"loops.*.downlink.network.delay={DELAY_S:g}"]
        with Hogs(hogs, 30.0 * seconds + 180, self.ncs._child_setup) as h:
            run = self.emulate(name, SCENARIO, base + sets)
            hog = h.check()
        res = {"hog_check": hog, "hogs_left": [m[0] for m in h.left], "loadavg_end": list(os.getloadavg())}
        self.fidelity_check_hogs(f"emulator {row}", res)
        if not run:
            res["error"] = "the run failed (see errors)"
            return res
        L = run["summary"]["loops"][0]
        loop_dir = os.path.join(run["dir"], L["name"])
        delay, jitter, clock = configured_delays(run["dir"])
        ex = stats(excess_us(loop_dir, delay))
        timing = L.get("timing")
        tol = clock.get("timing_tolerance")
        notes = []
        if timing:
            src = "summary.json timing"
        else:
            timing = csv_lateness(loop_dir, tol * 1e6 if isinstance(tol, (int, float)) else None)
            src = timing["source"] if timing else None
            notes.append("field missing: summary.json loops[].timing" + (
                " (lateness computed from the intended_ns columns)" if timing else "; no intended_ns column in the CSV files either"))
        expected = int(round(seconds * hz)) + 1
        recs = L.get("records") or {}
        rows = {sig: (recs.get(sig) or {}).get("rows") for sig in SIGNALS if sig in recs}
        if not recs:
            notes.append("field missing: summary.json loops[].records")
        lost = sum(((recs.get(s) or {}).get("lost") or 0) for s in rows)
        res.update({"rate_hz": hz, "duration_s": seconds, "sets": sets, "configured_delay_s": delay, "configured_jitter_s": jitter,
                    "excess_us": ex, "timing": timing, "timing_source": src, "lateness_us": lateness_of(timing),
                    "late_samples": (timing or {}).get("late_samples"), "verdict": (timing or {}).get("verdict"),
                    "verdict_reason": (timing or {}).get("reason"), "deadline_misses": L.get("deadline_misses"),
                    "actuator_timeouts": L.get("actuator_timeouts"), "rows": rows, "expected_rows": expected,
                    "rows_min": min([v for v in rows.values() if v is not None], default=None), "records_lost": lost,
                    "all_recorded": bool(rows) and all(v is not None and v >= expected for v in rows.values()),
                    "recorder_latency_us": L.get("latency_us"), "resources": run["resources"], "notes": notes})
        if jitter:
            notes.append(f"network.jitter {jitter * 1e3:g} ms configured: not subtracted from the excess")
        lt = res["lateness_us"] or {}
        log(f"fidelity {row}: excess p50 {_r(ex['p50'])} p99 {_r(ex['p99'])} p99.9 {_r(ex['p999'])} max {_r(ex['max'])} us; "
            f"lateness p99 {_r(lt.get('p99'))} us; late {res['late_samples']}; deadline misses {res['deadline_misses']}; "
            f"rows min {res['rows_min']} of {expected}" + (f"; hogs {hog['cpu_cores']:.2f} cores" if hog else ""))
        self.drop_csv(run)
        return res

    def section_fidelity(self):
        dur = DURATIONS[self.args.mode]
        root = os.geteuid() == 0
        res = {"durations": dur, "root": root, "hogs": HOGS, "delay_per_channel_s": DELAY_S, "priority": PRIORITY,
               "targets": {}, "notes": [], "floor": {}, "rows": {}, "targets_goal": TARGETS}
        self.results["fidelity"] = res  # what was measured, also when the driver is stopped half-way
        notes = res["notes"]
        have_cyclic, have_stress = bool(shutil.which("cyclictest")), bool(shutil.which("stress-ng"))
        if not have_cyclic:
            notes.append("cyclictest not installed (Debian package rt-tests): no floor, no ratios")
        if not have_stress:
            notes.append("stress-ng not installed (Debian package stress-ng): the rows with hogs are not run")
        if not root:
            notes.append("not root: the privileged rows (SCHED_FIFO, memory locking, pinning) and the SCHED_FIFO floor "
                         "are not run (they need root or CAP_SYS_NICE + CAP_IPC_LOCK)")
        # Which of the new scenario fields this build accepts.
        accepted, forms = {}, {}
        for field, values in NEW_FIELDS.items():
            for value in values:
                ok, why = self.fidelity_accepts(field, value)
                if ok:
                    forms[field] = value
                    break
            accepted[field] = ok
            if not ok:
                notes.append(f"field missing: {field} not accepted by this build's ncs-check ({why.splitlines()[-1] if why else ''})")
        res["fields_accepted"] = accepted

        conds = [("idle", 0)] + ([("hogs", HOGS)] if have_stress else [])
        # The floor: cyclictest, SCHED_FIFO (root) and SCHED_OTHER, idle and with hogs.
        if have_cyclic:
            for cond, hogs in conds:
                for fifo in ((True, False) if root else (False,)):
                    key = f"{cond}_{'fifo' if fifo else 'other'}"
                    if self.stopping:
                        return
                    res["floor"][key] = self.cyclictest(key, fifo, hogs, dur["floor_s"])

        # Explicit on both sides: real time defaults to SCHED_FIFO 50 + memory locking where allowed.
        priv = [f"clock.realtime_priority={PRIORITY}", "clock.lock_memory=true"]
        unpriv = ["clock.realtime_priority=0", "clock.lock_memory=false"]
        cpu = "1" if (os.cpu_count() or 1) > 1 else "0"
        pin = f"[{cpu}]" if forms.get("clock.cpus", "").startswith("[") else cpu
        # (row, condition, privileged, rate, sets, the field that makes the row, what it shows)
        matrix = [
            ("100hz_idle_unprivileged", "idle", False, 100, unpriv, None, "normal scheduling, no hogs"),
            ("100hz_idle_privileged", "idle", True, 100, priv, None, "SCHED_FIFO 50 + mlockall, no hogs"),
            ("100hz_hogs_unprivileged", "hogs", False, 100, unpriv, None, "normal scheduling, 2 CPU hogs"),
            ("100hz_hogs_privileged", "hogs", True, 100, priv, None, "SCHED_FIFO 50 + mlockall, 2 CPU hogs (the target)"),
            ("100hz_hogs_privileged_no_anchoring", "hogs", True, 100, priv + ["clock.anchoring=false"], "clock.anchoring",
             "as the target row, anchoring off: what anchoring buys"),
            ("100hz_hogs_privileged_no_lead", "hogs", True, 100, priv + ["clock.delivery_lead=0"], "clock.delivery_lead",
             "as the target row, no delivery lead: what the consumers' hold buys"),
            ("100hz_hogs_privileged_no_lock", "hogs", True, 100, [f"clock.realtime_priority={PRIORITY}", "clock.lock_memory=false"],
             "clock.lock_memory",
             "as the target row without mlockall: what memory locking buys"),
            ("100hz_hogs_privileged_pinned", "hogs", True, 100, priv + [f"clock.cpus={pin}"], "clock.cpus",
             f"as the target row, the loop's processes pinned to CPU {cpu}: what pinning buys"),
            ("1khz_idle_privileged", "idle", True, 1000, priv, None, "1 kHz, SCHED_FIFO 50 + mlockall, no hogs"),
            ("1khz_hogs_privileged", "hogs", True, 1000, priv, None, "1 kHz, SCHED_FIFO 50 + mlockall, 2 CPU hogs"),
        ]
        for row, cond, privileged, hz, sets, needs, what in matrix:
            entry = {"condition": cond, "privileged": privileged, "rate_hz": hz, "what": what}
            res["rows"][row] = entry
            if privileged and not root:
                entry["skipped"] = "needs root (SCHED_FIFO, memory locking)"
                continue
            if cond == "hogs" and not have_stress:
                entry["skipped"] = "stress-ng not installed"
                continue
            if needs and not accepted.get(needs, True):
                entry["skipped"] = f"field missing: {needs} not in this build"
                continue
            used, dropped = [], []
            for s in sets:
                field = s.split("=", 1)[0]
                (dropped if not accepted.get(field, True) else used).append(s)
            if self.stopping:
                return
            seconds = dur["hz100_s"] if hz == 100 else dur["khz_s"]
            entry.update(self.fidelity_emulate(row, hz, seconds, HOGS if cond == "hogs" else 0, used))
            if dropped:
                entry.setdefault("notes", []).append("field missing, run without: " + ", ".join(dropped))
            floor = res["floor"].get(f"{cond}_{'fifo' if privileged else 'other'}") or {}
            entry["floor"] = f"{cond}_{'fifo' if privileged else 'other'}" if floor else None
            fl = floor.get("latency_us") or {}
            for fig in ("excess_us", "lateness_us"):
                s = entry.get(fig) or {}
                entry[fig.replace("_us", "_over_floor")] = {q: ratio(s.get(q), fl.get(q)) for q in ("p50", "p99", "p999", "max")}
        self.fidelity_targets(res)

    def fidelity_targets(self, res):
        T, rows, floor = res["targets"], res["rows"], res["floor"]
        dur = res["durations"]

        def fig(row, f, q):
            return ((rows.get(row) or {}).get(f) or {}).get(q)

        def status(row):
            r = rows.get(row) or {}
            return r.get("skipped") or r.get("error") or r.get("invalid")

        g = TARGETS["hogs_privileged_100hz"]
        p99, p999 = fig("100hz_hogs_privileged", "excess_us", "p99"), fig("100hz_hogs_privileged", "excess_us", "p999")
        fl = (floor.get("hogs_fifo") or {}).get("latency_us") or {}
        T["hogs_privileged_100hz"] = {
            "what": "100 Hz, 2 + 2 ms, 2 CPU hogs, privileged: excess p99 <= 250 us and p99.9 <= 1 ms (about 5x / 10x cyclictest's)",
            "excess_p99_us": p99, "excess_p999_us": p999, "floor_p99_us": fl.get("p99"), "floor_p999_us": fl.get("p999"),
            "ratio_p99": ratio(p99, fl.get("p99")), "ratio_p999": ratio(p999, fl.get("p999")), "goal": g,
            "met": None if p99 is None or p999 is None else (p99 <= g["excess_p99_us"] and p999 <= g["excess_p999_us"]),
            "not_run": status("100hz_hogs_privileged")}
        g = TARGETS["idle_unprivileged_100hz"]
        p99 = fig("100hz_idle_unprivileged", "excess_us", "p99")
        fl = (floor.get("idle_other") or {}).get("latency_us") or {}
        T["idle_unprivileged_100hz"] = {
            "what": "100 Hz, 2 + 2 ms, idle, unprivileged: excess p99 <= 1 ms", "excess_p99_us": p99,
            "floor_p99_us": fl.get("p99"), "ratio_p99": ratio(p99, fl.get("p99")), "goal": g,
            "met": None if p99 is None else p99 <= g["excess_p99_us"], "not_run": status("100hz_idle_unprivileged")}
        for cond in ("idle", "hogs"):
            row = f"1khz_{cond}_privileged"
            r = rows.get(row) or {}
            late, misses = r.get("late_samples"), r.get("deadline_misses")
            # Misses: the late samples of the timing block; before it lands, the summary's deadline misses.
            m = late if late is not None else misses
            ok = None if m is None or r.get("all_recorded") is None else (m == TARGETS["khz_misses"] and r["all_recorded"])
            T[f"khz_{cond}"] = {
                "what": f"1 kHz {TARGETS['khz_duration_s']:.0f} s, {cond if cond == 'idle' else '2 hogs'}, privileged: 0 misses, every sample recorded",
                "late_samples": late, "deadline_misses": misses, "misses_from": "timing.late_samples" if late is not None else "deadline_misses",
                "rows_min": r.get("rows_min"), "expected_rows": r.get("expected_rows"), "all_recorded": r.get("all_recorded"),
                "duration_s": dur["khz_s"], "full_duration": dur["khz_s"] >= TARGETS["khz_duration_s"],
                "met": ok, "not_run": status(row)}
        for k, t in T.items():
            log(f"fidelity target {k}: met {t['met']}" + (f" ({t['not_run']})" if t.get("not_run") else ""))


def _r(x):
    return "n/a" if x is None else f"{x:.0f}"


# ---------------------------------------------------------------- report
def fidelity_markdown(R, f, pct_cells):
    """The section's tables for bench.md (f: the report's number format)."""
    F = (R.get("results") or {}).get("fidelity")
    if not F:
        return []
    o = ["## Fidelity: real time against cyclictest's floor (same run)\n"]
    d = F["durations"]
    o.append(f"cyclictest {f(d['floor_s'], 'g')} s per floor; emulator `scenarios/section5_realtime.yaml`, "
             f"{F['delay_per_channel_s'] * 1e3:g} + {F['delay_per_channel_s'] * 1e3:g} ms channel delays, 100 Hz "
             f"{f(d['hz100_s'], 'g')} s, 1 kHz {f(d['khz_s'], 'g')} s; hogs: `stress-ng --cpu {F['hogs']}`; privileged: "
             f"`clock.realtime_priority: {F['priority']}` + `clock.lock_memory: true`. Excess = (send_ns - sensor_ns) of "
             f"input.csv minus the configured delays; lateness = send_ns - intended_ns of every row. All figures in us.\n")
    for n in F.get("notes", []):
        o.append(f"- {n}")
    if F.get("notes"):
        o.append("")
    o.append("| floor | policy | hogs (cores used) | wake-ups | p50 | p90 | p99 | p99.9 | max | overflows | load after |")
    o.append("|---|---|---|---|---|---|---|---|---|---|---|")
    for k, c in F["floor"].items():
        s = c.get("latency_us")
        hog = c.get("hog_check")
        hogs = f"{c['hogs']} ({f(hog['cpu_cores'], '.2f')})" if hog else "0"
        if not s:
            o.append(f"| {k} | {c['policy']} | {hogs} | failed: {c.get('error', '')} | | | | | | | |")
            continue
        o.append(f"| {k} | {c['policy']} | {hogs} | {s['count']} | {pct_cells(s)} | {s['overflows']} | {_load(c, f)} |")
    o.append("")
    o.append("| row | what | excess p50 / p99 / p99.9 / max | x floor p99 / p99.9 | lateness p50 / p99 / p99.9 / max | "
             "late / deadline misses | rows min / expected | hogs (cores) | floor | load after |")
    o.append("|---|---|---|---|---|---|---|---|---|---|")
    for k, r in F["rows"].items():
        if r.get("skipped") or r.get("error"):
            o.append(f"| {k} | {r['what']} | not run: {r.get('skipped') or r.get('error')} | | | | | | | |")
            continue
        ex, lt = r.get("excess_us") or {}, r.get("lateness_us") or {}
        xo = r.get("excess_over_floor") or {}
        four = lambda s: " / ".join(f(s.get(q), ".0f") for q in ("p50", "p99", "p999", "max"))
        lat = four(lt) if lt else "field missing"
        hog = r.get("hog_check")
        late = r.get("late_samples")
        o.append(f"| {k} | {r['what']}{'; ' + '; '.join(r['notes']) if r.get('notes') else ''} | {four(ex)} | "
                 f"{_x(xo.get('p99'), f)} / {_x(xo.get('p999'), f)} | {lat} | "
                 f"{'n/a' if late is None else late} / {r.get('deadline_misses')} | {r.get('rows_min')} / {r.get('expected_rows')} | "
                 f"{f(hog['cpu_cores'], '.2f') if hog else ''} | {r.get('floor') or 'n/a'} | {_load(r, f)} |")
    o.append("")
    T = F.get("targets") or {}
    if T:
        o.append("| target | measured | x floor | met |")
        o.append("|---|---|---|---|")
        t = T.get("hogs_privileged_100hz") or {}
        o.append(f"| {t.get('what')} | p99 {f(t.get('excess_p99_us'), '.0f')}, p99.9 {f(t.get('excess_p999_us'), '.0f')} us "
                 f"(floor {f(t.get('floor_p99_us'), '.0f')} / {f(t.get('floor_p999_us'), '.0f')}) | "
                 f"{_x(t.get('ratio_p99'), f)} / {_x(t.get('ratio_p999'), f)} | {_met(t, f)} |")
        t = T.get("idle_unprivileged_100hz") or {}
        o.append(f"| {t.get('what')} | p99 {f(t.get('excess_p99_us'), '.0f')} us (floor {f(t.get('floor_p99_us'), '.0f')}) | "
                 f"{_x(t.get('ratio_p99'), f)} | {_met(t, f)} |")
        for k in ("khz_idle", "khz_hogs"):
            t = T.get(k) or {}
            dur = "" if t.get("full_duration") else f" (this run {f(t.get('duration_s'), 'g')} s)"
            o.append(f"| {t.get('what')}{dur} | {t.get('late_samples') if t.get('late_samples') is not None else 'n/a'} late, "
                     f"{f(t.get('deadline_misses'), 'd')} deadline misses (counted: {t.get('misses_from')}); rows min "
                     f"{t.get('rows_min')} of {t.get('expected_rows')} | | {_met(t, f)} |")
        o.append("")
    return o


def _load(r, f):
    la = r.get("loadavg_end")
    return f(la[0], ".1f") if la else ""


def _x(v, f):
    return "n/a" if v is None else f(v, ".1f") + "x"


def _met(t, f):
    if t.get("not_run"):
        return f"not run ({t['not_run']})"
    return "n/a" if t.get("met") is None else ("yes" if t["met"] else "NO")
