"""Supervision of a run: the processes it starts (Proc), their alive records (AlivePipe), hang
detection, stopping them (terminate), and the run loop itself (run_scenario)."""
import ctypes
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time

from .domains import DomainLock
from .keys import require_keystore
from .paths import PYTHON, binary, data_path, log, test_break
from .plan import plan
from . import wall
from .report import print_summary, show_progress, summarize, warn_incomplete_records
from .shm import clean_domain_ports, clean_shm, remove_run_shm, shm_files_of


PR_SET_PDEATHSIG = 1


def _child_setup():
    # A child dies with the launcher even if the launcher is killed with SIGKILL.
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def signal_name(n):
    try:
        return signal.Signals(n).name
    except ValueError:
        return f"signal {n}"


def exit_text(rc):
    """'exit code 143 (stopped by SIGTERM)', 'killed by signal SIGKILL', ..."""
    if rc is None:
        return "still running"
    if rc < 0:
        return f"killed by signal {signal_name(-rc)}"
    if rc == 124:
        return "exit code 124 (hung: killed by its guard)"
    if 128 < rc < 160:
        return f"exit code {rc} ({'killed by' if rc - 128 in (6, 9, 11) else 'stopped by'} {signal_name(rc - 128)})"
    return f"exit code {rc}"


def process_state(pid):
    """The state letter of /proc/<pid>/stat, with its meaning; None if the process is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            st = f.read()
    except OSError:
        return None
    letter = st[st.rfind(")") + 2:][:1]
    return {"T": "T (stopped, e.g. SIGSTOP)", "t": "t (stopped by a tracer)", "D": "D (uninterruptible sleep)",
            "R": "R (running)", "S": "S (sleeping)", "Z": "Z (zombie)"}.get(letter, letter)


class AlivePipe:
    """One pipe for every process of a run: each process's main thread writes 16-byte records
    {pid, kind, arg, 0} (kind 'A' alive, every 100 ms; 'E' ending; 'C' from ncs-bridge-guard: arg
    is its child, the bridge; 'X' from ncs-bridge-guard: its child failed, arg is the guard's exit
    code, sent before it holds the base at zero). A process whose records stop while it still
    exists is hung."""

    REC = 16

    def __init__(self):
        self.r, self.w = os.pipe()
        os.set_blocking(self.r, False)
        os.set_blocking(self.w, False)  # a full pipe drops records, never blocks a process
        os.set_inheritable(self.w, True)
        self.buf = b""
        self.last = {}      # pid -> monotonic time of its last record
        self.ended = set()  # pids that said 'E'
        self.owner = {}     # pid -> pid of the process the launcher started (the guard for a bridge)
        self.child_failed = {}  # guard pid -> its exit code to come (its bridge failed)

    def read(self):
        import struct
        while True:
            try:
                chunk = os.read(self.r, 65536)
            except BlockingIOError:
                break
            if not chunk:
                break
            self.buf += chunk
        now = time.monotonic()
        n = len(self.buf) // self.REC * self.REC
        for i in range(0, n, self.REC):
            pid, kind, arg, _ = struct.unpack("<iiii", self.buf[i:i + self.REC])
            self.last[pid] = now
            if kind == ord("E"):
                self.ended.add(pid)
            elif kind == ord("C"):
                self.owner[arg] = pid
                self.last[arg] = now
            elif kind == ord("X"):
                self.child_failed.setdefault(pid, arg)
        self.buf = self.buf[n:]

    def _silent(self, procs, longer_than):
        """(owner proc, pid, seconds silent, state) of every live pid of the run (a process or a
        child it reported) silent for longer than `longer_than` s, longest silent first; pids gone
        or zombies are left out (their exit is reported by their parent)."""
        now = time.monotonic()
        by_pid = {p.p.pid: p for p in procs if p.poll() is None}
        for pid, t in sorted(self.last.items(), key=lambda kv: kv[1]):
            owner = by_pid.get(self.owner.get(pid, pid))
            if owner is None or pid in self.ended or now - t <= longer_than:
                continue
            state = process_state(pid)
            if state is not None and not state.startswith("Z"):
                yield owner, pid, now - t, state

    def stopped(self, procs):
        """(proc, pid, seconds silent, state) of a process of the run that is stopped now (state
        T, SIGSTOP), however short its silence so far; None when none is."""
        return next((h for h in self._silent(procs, -1.0) if h[3].lower().startswith("t")), None)

    def hung(self, procs, after, stopped_after=0.5):
        """(proc, pid, seconds silent, state) of a hung process: stopped (state T, SIGSTOP) and
        silent for longer than `after`, or silent for max(10 s, 5 after) in any other state (a
        deadlock; a process merely starved of CPU or of a lock on a loaded host must not be
        taken for one). A stopped one first, else the one silent longest."""
        found = [h for h in self._silent(procs, after)
                 if (h[2] > min(after, stopped_after) if h[3].lower().startswith("t")  # stopped: unambiguous
                     else h[2] > max(10.0, 5 * after))]  # else starved of CPU or of a lock, or deadlocked
        found.sort(key=lambda h: not h[3].lower().startswith("t"))  # stable: then the longest silent
        return found[0] if found else None

    def close(self):
        for fd in (self.r, self.w):
            try:
                os.close(fd)
            except OSError:
                pass


class Proc:
    def __init__(self, name, cmd, logdir, kind, alive=None):
        self.name, self.cmd, self.kind = name, cmd, kind
        self.log_path = os.path.join(logdir, name.replace("/", "_") + ".log")
        self.log = open(self.log_path, "w")
        self.log.write("$ " + " ".join(cmd) + "\n")
        self.log.flush()
        env, fds = None, ()
        if alive is not None:
            env, fds = dict(os.environ, NCS_ALIVE_FD=str(alive.w)), (alive.w,)
        self.p = subprocess.Popen(cmd, stdout=self.log, stderr=subprocess.STDOUT, preexec_fn=_child_setup,
                                  env=env, pass_fds=fds)
        self.started = time.monotonic()

    def poll(self):
        return self.p.poll()

    def describe_exit(self):
        return exit_text(self.p.returncode)

    def tail(self, n=8):
        try:
            with open(self.log_path) as f:
                return "".join(f.readlines()[-n:])
        except OSError:
            return ""


def demote(p):
    """Normal scheduling for every thread of p. A SCHED_FIFO thread that never yields (a middleware
    thread spinning, the loop's processes pinned to one CPU) keeps every other thread of that
    priority on its CPU from running, the exit of a killed process included; at normal scheduling
    each gets its turn."""
    try:
        tids = os.listdir(f"/proc/{p.p.pid}/task")
    except OSError:
        return
    for t in tids:
        try:
            os.sched_setscheduler(int(t), os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass


POLICY = {0: "OTHER", 1: "FIFO", 2: "RR", 3: "BATCH", 5: "IDLE", 6: "DEADLINE"}


def thread_report(procs):
    """Every thread of the run's live processes: state, policy and priority, CPU time, the CPU it
    last ran on, where it sleeps (wchan) and, as root, its kernel stack. Written when a process
    hangs: which thread held the CPU or the lock is the evidence a hang leaves."""
    out = []
    for p in procs:
        if p.poll() is not None:
            continue
        try:
            tids = sorted(os.listdir(f"/proc/{p.p.pid}/task"), key=int)
        except OSError:
            continue
        out.append(f"{p.name} (pid {p.p.pid})")
        for t in tids:
            base = f"/proc/{p.p.pid}/task/{t}"
            try:
                with open(base + "/stat") as f:
                    st = f.read()
                comm, rest = st[st.index("(") + 1:st.rindex(")")], st[st.rindex(")") + 2:].split()
                with open(base + "/wchan") as f:
                    wchan = f.read().strip() or "-"
            except (OSError, ValueError):
                continue
            # rest[0] is field 3 (state): utime 14, stime 15, rt_priority 40, policy 41, processor 39
            ticks = int(rest[11]) + int(rest[12])
            line = (f"  tid {t:>7} {comm:<16} {rest[0]} {POLICY.get(int(rest[38]), rest[38])} {rest[37]:>2} "
                    f"cpu {ticks / os.sysconf('SC_CLK_TCK'):.2f} s on CPU {rest[36]} wchan {wchan}")
            try:
                with open(base + "/stack") as f:
                    stack = [l.split()[-1] for l in f.read().splitlines() if l.strip()]
                line += " stack " + " < ".join(stack[:8])
            except OSError:
                pass
            out.append(line)
    return "\n".join(out) + "\n"


def terminate(procs, grace=5.0, sig=signal.SIGTERM, demote_first=False):
    """Stops the processes: SIGTERM (final reports, flushed within 2 s) or SIGUSR1 (a failed
    run: flushed within 0.3 s, since dead peers never acknowledge); SIGKILL after `grace`, to
    every late process at once (one of them may be what keeps another from ending), each demoted
    to normal scheduling first. demote_first: demote before the signal too (a failed run). Never
    waits without a bound."""
    alive = [p for p in procs if p.poll() is None]
    for p in alive:
        if demote_first:
            demote(p)
        try:
            p.p.send_signal(sig)
        except ProcessLookupError:
            pass
    deadline = time.monotonic() + grace
    late = []
    for p in alive:
        try:
            p.p.wait(max(0.05, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            late.append(p)
    for p in late:
        log(f"{p.name} did not stop within {grace:g} s of {signal_name(sig)}: killing it")
        demote(p)
        p.p.kill()
    for p in late:
        try:
            p.p.wait(10)
        except subprocess.TimeoutExpired:
            log(f"{p.name} (pid {p.p.pid}) is still there 10 s after SIGKILL (process state "
                f"{process_state(p.p.pid)})")


class Interrupted(Exception):
    pass


def print_external_contract(loops, domain, startup_timeout):
    """Prints what each external unit (loops.<loop>.<role>.external: true) must publish and
    subscribe; returns [(loop, role, endpoints)]."""
    externals = [(l["name"], e["role"], e["endpoints"]) for l in loops for e in l.get("external", [])]
    for loop, role, eps in externals:
        log(f"external unit: {role} of loop {loop} (not started; start yours now: DDS domain {domain}, "
            f"matched within clock.startup_timeout = {startup_timeout:g} s). docs/EXTERNAL.md:")
        for e in eps:
            opt = " (required)" if e["required"] else " (optional)"
            sys.stderr.write(f"    {e['direction']:<9} {e['topic']}  type {e['type']}{opt}\n"
                             f"              QoS: {e['qos']}\n")
    return externals


def external_missing(externals, startup_timeout):
    parts = []
    for loop, role, eps in externals:
        req = [f"{e['direction']} {e['topic']}" for e in eps if e["required"]]
        parts.append(f"{role} of loop {loop} ({', '.join(req)})")
    return (f"external unit never appeared within clock.startup_timeout = {startup_timeout:g} s: "
            + "; ".join(parts) + "; the loop did not start")


def start_live(live):
    """The live view (ncs run --live: tools/ncslib/live.py) before any process starts, or None."""
    if live is None:
        return None
    from .live import LiveError
    try:
        return live()
    except LiveError as e:
        log(str(e))
        raise SystemExit(2)


def realtime_note(info):
    """One line when the real-time setup the scenario asks for is not permitted here (the run goes on)."""
    rt = info.get("realtime", {})
    refused = []
    if int(rt.get("priority", 0)) > 0 and not rt.get("fifo_permitted", True):
        refused.append(f"SCHED_FIFO {rt['priority']} (clock.realtime_priority)")
    if rt.get("lock_memory") and not rt.get("lock_permitted", True):
        refused.append("memory locking (clock.lock_memory)")
    if not refused:
        return None
    return ("real-time setup not permitted: " + " and ".join(refused) + " need root, CAP_SYS_NICE/an rtprio limit "
            "or an unlimited memlock limit; going on unprivileged (timing: see summary.json)")


def _failed(procs, sims, alive):
    """Processes of the run that failed: a guard that reported its bridge's failure first (it is
    still holding the base at zero), then every one that exited non-zero."""
    failed = [p for p in procs if p.poll() is None and p.p.pid in alive.child_failed]
    return failed + [p for p in procs + sims if p.poll() not in (None, 0)]


PEER_FAILED = re.compile(r"\] (\w+) of loop (\S+) failed: (stopped by SIG\w+|killed by SIG\w+)")


def _peer_named(p, procs):
    """(process, how) of the unit that p's log says failed by a signal ('controller of loop qbot
    failed: stopped by SIGTERM ...'): p then failed because of it."""
    for m in reversed(list(PEER_FAILED.finditer(p.tail(20)))):
        for q in procs:
            if q is not p and q.name in (f"{m.group(1)}/{m.group(2)}", m.group(1)):
                return q, m.group(3) + f" (as {p.name} reports)"
    return None


def _own_code(p, alive):
    """The exit code of p, or of the bridge its guard reported."""
    return alive.child_failed[p.p.pid] if p.poll() is None else p.poll()


def _by_signal(code):
    """An exit by a signal (or a hang the guard killed): a cause, not a consequence."""
    return code is not None and (code < 0 or code == 124 or 128 < code < 160)


# A secured run whose processes did not all match within clock.startup_timeout is started again
# from nothing, at most this many times in all: Fast DDS 2.9.1 leaves a pair of participants
# half-authenticated now and then, and the units' own rejoins (common/dds_process.cpp) mend most
# such starts, not every one (docs/SECURITY.md, "Start-up").
START_ATTEMPTS = 3


def run_scenario(scenario, sets, out, quiet=False, timeout=None, plot=True, label=None, live=None):
    """One run: returns (exit code, summary dict or None). live: a factory of the live view.
    A secured start that did not match is made again (START_ATTEMPTS); the failed start's logs are
    kept in out/start-attempt-N/, and summary.json says "start_attempts"."""
    for attempt in range(1, START_ATTEMPTS + 1):
        # The live view serves one run; NCS_TEST_BREAK_NO_RESTART: the negative control of the restart.
        may_restart = attempt < START_ATTEMPTS and live is None and not test_break("NO_RESTART")
        code, summary, unmatched = _run_once(scenario, sets, out, quiet, timeout, plot, label, live, may_restart)
        if not unmatched:
            if attempt > 1:
                _note_start_attempts(out, summary, attempt)
            return code, summary
        keep = os.path.join(out, f"start-attempt-{attempt}")
        shutil.rmtree(keep, ignore_errors=True)
        os.makedirs(keep)
        for name in ("logs", "summary.json"):
            if os.path.exists(os.path.join(out, name)):
                os.rename(os.path.join(out, name), os.path.join(keep, name))
        log(f"secured start: not every process matched within clock.startup_timeout (Fast DDS 2.9.1 left a "
            f"handshake half done); starting the run again, attempt {attempt + 1} of {START_ATTEMPTS} (the failed "
            f"start's logs: {keep})")
    raise AssertionError("unreachable: the last attempt never restarts")


def _note_start_attempts(out, summary, attempts):
    """summary.json of a run that started at its attempt `attempts` says so."""
    spath = os.path.join(out, "summary.json")
    if summary is None or not os.path.exists(spath):
        return
    summary["start_attempts"] = attempts
    with open(spath + ".tmp", "w") as f:
        json.dump(summary, f, indent=2)
    os.replace(spath + ".tmp", spath)


def _run_once(scenario, sets, out, quiet, timeout, plot, label, live, may_restart):
    """One attempt of run_scenario: (exit code, summary or None, whether it was a secured start that
    did not match and is to be made again; nothing after the stop is done then)."""
    unmatched_start = False
    began_ns = wall.run_began_ns()
    os.makedirs(out, exist_ok=True)
    resolved = os.path.join(out, "scenario.resolved.yaml")
    info = plan(scenario, sets, resolved)   # validation: nothing starts on a bad scenario
    require_keystore(info)                  # secured run: every identity loads, or nothing starts
    live = start_live(live)                 # its port taken, or nothing starts
    lock = DomainLock(info["domain"])
    domain = lock.domain
    logdir = os.path.join(out, "logs")
    os.makedirs(logdir, exist_ok=True)
    for stale in ("summary.json", "progress.json", "summary.json.tmp", "progress.json.tmp", "wall.json"):
        if os.path.exists(os.path.join(out, stale)):
            os.remove(os.path.join(out, stale))
    # --out for every process: in lockstep the units write the signal files themselves
    # (recording.collect: local); the recorder writes the metadata and the summary.
    common = ["--scenario", resolved, "--domain", str(domain), "--out", out]
    procs = []
    sims = []
    alive = AlivePipe()
    owned_shm = set()
    label = label or info["name"]
    log(f"{label}: {len(info['loops'])} loop(s), {info['mode']}, T = {info['period']} s, "
        f"{info['duration']} s, domain {domain}, output {out}")
    note = realtime_note(info)
    if note:
        log(note)

    def on_sigint(signum, frame):
        raise Interrupted()

    old_int = signal.signal(signal.SIGINT, on_sigint)
    old_term = signal.signal(signal.SIGTERM, on_sigint)
    code = 0
    why = []  # why the run failed (the launcher's own words), for summary.json
    try:
        loops = info["loops"]
        per_role = info["layout"] == "per-role"
        bridge_sets, bridge_devices = {}, {}
        for l in loops:
            if l["plant_process"] == "bridge" and l["bridge_device"] == "sim":
                link = f"/tmp/ncs-kobuki-{domain}-{l['name']}"
                # --linger: the simulated base outlives the launcher's death like a real one does,
                # so the last commands of the bridge and its guard are received and logged.
                # The simulated base stands in for the robot's own microcontroller, which no load on
                # this computer slows down: with a SCHED_FIFO loop it runs SCHED_FIFO too (chrt).
                rt = info.get("realtime", {})
                chrt = (["chrt", "-f", str(min(97, int(rt["priority"]) + 10))]
                        if int(rt.get("priority", 0)) > 0 and rt.get("fifo_permitted") and shutil.which("chrt") else [])
                sims.append(Proc(f"kobuki-sim/{l['name']}", chrt + [binary("ncs-kobuki-sim"), "--link", link, "--linger", "3",
                                                              "--log", os.path.join(out, l["name"] + "_kobuki_commands.csv")],
                                 logdir, "sim"))
                bridge_sets[l["name"]] = ["--set", f"loops.{l['name']}.bridge.device={link}"]
                bridge_devices[l["name"]] = link
                for _ in range(100):
                    if os.path.exists(link):
                        break
                    time.sleep(0.02)
        if info["transport"] == "discovery-server" and not os.environ.get("NCS_EXTERNAL_DISCOVERY_SERVER"):
            # The run's own discovery server (Debian's fastdds-tools); set NCS_EXTERNAL_DISCOVERY_SERVER to use yours.
            ip, port = info["discovery_server"].rsplit(":", 1)
            # The server binary itself, not the `fastdds discovery` wrapper: the wrapper is a Python
            # script whose child survived the wrapper's SIGTERM (a leftover server per run).
            server = shutil.which("fast-discovery-server")
            cmd = [server] if server else [shutil.which("fastdds") or "fastdds", "discovery"]
            sims.append(Proc("discovery-server", cmd + ["-i", "0", "-l", ip, "-p", port], logdir, "sim"))
            time.sleep(0.5)
        if info["recording"]:
            procs.append(Proc("recorder", [binary("ncs-record")] + common + ["--all-loops"], logdir, "recorder",
                              alive))
        # The middle roles of a loop come from ncs-check (loop_peer_roles in C++: the roles the plant waits for).
        roles = [(r["role"], r["exe"], list(r["args"])) for r in info["roles"]]
        if per_role:
            sim_loops = [l["name"] for l in loops if l["plant_process"] == "plant"]
            for role, exe, extra in roles:
                procs.append(Proc(role, [binary(exe)] + common + ["--all-loops"] + extra, logdir, "middle", alive))
            if sim_loops:
                procs.append(Proc("plant", [binary("ncs-plant")] + common + [a for n in sim_loops for a in ("--loop", n)],
                                  logdir, "plant", alive))
        else:
            for l in loops:
                external = {e["role"] for e in l.get("external", [])}
                for role, exe, extra in roles:
                    if role in external:
                        continue  # the user's own program (docs/EXTERNAL.md)
                    procs.append(Proc(f"{role}/{l['name']}", [binary(exe)] + common + ["--loop", l["name"]] + extra,
                                      logdir, "middle", alive))
        # One ncs-medium per shared medium in use, between the channels of every loop on it (docs/NETWORKS.md).
        for m in info.get("networks", []):
            if m["channels"]:
                procs.append(Proc(f"medium/{m['name']}", [binary("ncs-medium")] + common + ["--medium", m["name"]],
                                  logdir, "middle", alive))
        for l in loops:
            if l["plant_process"] == "bridge":
                # ncs-bridge-guard holds the device for the whole run and stops the base whatever
                # happens to the bridge (killed, aborted, hung: see bridge/README.md).
                device = bridge_devices.get(l["name"], l["bridge_device"])
                hang = min(0.15, float(l.get("bridge_watchdog", 0.2)))
                guard = [binary("ncs-bridge-guard"), "--device", device, "--hang-timeout", f"{hang:g}"]
                # The guard runs above the loop (and the bridge's serial thread) when the loop is SCHED_FIFO.
                prio = int(info.get("realtime", {}).get("priority", 0))
                if prio > 0 and info.get("realtime", {}).get("fifo_permitted"):
                    guard += ["--priority", str(min(98, prio + 20))]
                guard += ["--"]
                procs.append(Proc(f"bridge/{l['name']}", guard + [binary("ncs-bridge")] + common + ["--loop", l["name"]]
                                  + bridge_sets.get(l["name"], []), logdir, "plant", alive))
            elif not per_role:
                procs.append(Proc(f"plant/{l['name']}", [binary("ncs-plant")] + common + ["--loop", l["name"]], logdir,
                                  "plant", alive))

        externals = print_external_contract(loops, domain, info["startup_timeout"])
        t_start = time.monotonic()
        limit = timeout or max(120.0, 30.0 * info["duration"] + 60.0)
        # A process of the run that stops answering (SIGSTOP, a deadlock) is named and the run
        # stopped: no alive record for HANG_AFTER s, or none at all within the startup time.
        # 1 s for a loop; a process serving many loops (or many processes on 2 cores) gets more.
        hang_after = float(os.environ.get("NCS_HANG_AFTER", 1.0 + 0.05 * max(0, len(info["loops"]) - 1)))
        # Loading a scenario of many loops and building their endpoints takes a while on 2 cores.
        first_alive_within = float(info.get("startup_timeout", 20.0)) + 15.0 + 1.0 * len(info["loops"])
        last_shown, last_shm = 0.0, 0.0
        loop_names = [l["name"] for l in loops]
        while True:
            alive.read()
            if live:
                live.update(procs, alive, loop_names)
            if time.monotonic() - last_shm > (0.2 if len(procs) <= 16 else 1.0):  # the run's own shm files
                last_shm = time.monotonic()
                owned_shm |= shm_files_of([p.p.pid for p in procs if p.poll() is None] + list(alive.owner))
            # A guard that reported its bridge's failure comes first: it is still holding the base
            # at zero (and exits after), while peers may fail because of the dead bridge meanwhile.
            failed = _failed(procs, sims, alive)
            # A stopped process (SIGSTOP) keeps the middleware's shared-memory locks: a peer waiting
            # on one gives up and aborts ("Interprocess mutex timeout", SIGABRT), or times out, before
            # the stopped one's silence counts as a hang. The stopped one is the cause then.
            stopped = alive.stopped(procs) if failed else None
            if failed and not stopped and not any(_by_signal(_own_code(q, alive)) for q in failed):
                # A peer fails (exit code 1) within milliseconds of the unit it lost, and may be seen
                # first: the unit's own death by a signal is what the run is stopped for. A short
                # settle finds it (the guard stops the base meanwhile, independently of this).
                settle = time.monotonic() + 0.3
                while time.monotonic() < settle and not any(_by_signal(_own_code(q, alive)) for q in failed):
                    time.sleep(0.02)
                    alive.read()
                    failed += [q for q in _failed(procs, sims, alive) if q not in failed]
            failed.sort(key=lambda q: not _by_signal(_own_code(q, alive)))  # stable: a guard's report next
            named = _peer_named(failed[0], procs) if failed and not _by_signal(_own_code(failed[0], alive)) else None
            if named:  # still flushing its reports after the signal: the peer's log names it and why
                failed.insert(0, named[0])
            if failed and not stopped:
                p = failed[0]
                if named:  # still running (flushing after its signal): its peer's log says how it failed
                    how = named[1]
                elif p.poll() is None:  # a guard that reported its bridge's failure
                    how = exit_text(alive.child_failed[p.p.pid])
                else:
                    how = p.describe_exit()
                if test_break("BLAME"):  # negative control: blame another process of the run
                    p = next(q for q in procs + sims if q is not p)
                secured = (info.get("security") or {}).get("enabled")
                if (may_restart and secured and not externals
                        and "did not match within clock.startup_timeout" in p.tail(20)):
                    unmatched_start = True
                if externals and "did not match within clock.startup_timeout" in p.tail(20):
                    # A peer of an external unit gave up waiting for it: name the unit and its topics.
                    msg = external_missing(externals, info["startup_timeout"])
                    log(msg)
                    why.append(msg)
                log(f"{p.name} failed ({how}); stopping the run. Last lines of {p.log_path}:")
                why.append(f"{p.name} failed ({how})" + "".join(
                    f": {l}" for l in p.tail(3).strip().splitlines() if l.strip() and not l.startswith("$ "))[:300])
                sys.stderr.write("  " + p.tail().replace("\n", "\n  ") + "\n")
                code = 1
                break
            h = stopped or alive.hung(procs, hang_after)
            if h:
                p, pid, silent, state = h
                if test_break("LEAVE_HUNG"):  # negative control: forget the stopped process, leave it behind
                    procs.remove(p)
                    pid = None
                if test_break("BLAME"):  # negative control: blame another process of the run
                    p = next(q for q in procs if q is not p)
                who = p.name if pid in (None, p.p.pid) else f"{p.name} (pid {pid} under pid {p.p.pid})"
                report = os.path.join(out, "logs", "hang-threads.txt")
                try:
                    with open(report, "w") as f:
                        f.write(thread_report(procs + sims))
                except OSError:
                    report = None
                log(f"{who} stopped answering: no sign of life for {silent:.1f} s, process state {state}; "
                    f"killing it and stopping the run" + (f" (every thread of the run: {report})" if report else ""))
                why.append(f"{who} stopped answering (process state {state})")
                if stopped:  # said after the cause, so that the first failure line stays the stopped one's
                    how = failed[0].describe_exit() if failed[0].poll() is not None else "reported a failure"
                    log(f"(meanwhile {failed[0].name}: {how}, waiting on the stopped process)")
                    why.append(f"meanwhile {failed[0].name}: {how}")
                try:
                    os.kill(pid, signal.SIGKILL) if pid else None
                except OSError:
                    pass
                code = 1
                break
            silent = [p for p in procs if p.poll() is None and p.p.pid not in alive.last
                      and time.monotonic() - p.started > first_alive_within
                      and (not (process_state(p.p.pid) or "").startswith(("R", "D"))
                           or time.monotonic() - p.started > 3 * first_alive_within)]
            if silent:
                log(f"{silent[0].name} never reported alive within {first_alive_within:.0f} s "
                    f"(process state {process_state(silent[0].p.pid)}); stopping the run")
                why.append(f"{silent[0].name} never reported alive")
                code = 1
                break
            quit_early = [p for p in procs if p.kind == "middle" and p.poll() == 0]
            if quit_early:
                log(f"{quit_early[0].name} exited before the plant finished; stopping the run")
                why.append(f"{quit_early[0].name} exited before the plant finished")
                code = 1
                break
            if all(p.poll() == 0 for p in procs if p.kind == "plant"):
                break
            if time.monotonic() - t_start > limit:
                log(f"run did not finish within {limit:.0f} s; stopping it")
                why.append(f"run did not finish within {limit:.0f} s")
                code = 1
                break
            if not quiet and time.monotonic() - last_shown > 1.0:
                last_shown = time.monotonic()
                show_progress(out, info["duration"])
            time.sleep(0.1)
        if live:
            live.update(procs, alive, loop_names)  # the cause of a failure, before the others stop
        if code != 0:  # a failed run: everything stops at once, without waiting for dead peers
            guards = [p for p in procs if p.name.startswith("bridge/")]  # they stop the base: never cut short
            for g in guards:
                if g.poll() is None:
                    g.p.send_signal(signal.SIGUSR1)
            # Demoted first: a failed run's processes must get the CPU to end (supervise.demote).
            terminate([p for p in procs if p not in guards], grace=1.0, sig=signal.SIGUSR1, demote_first=True)
            terminate(guards, sig=signal.SIGUSR1)
        # Orderly end: the middle units publish their final reports, then the recorder writes.
        # SIGUSR2 says "the run is over" (a unit that missed its plant's DONE heartbeat must not
        # take the stop for a failure); guards (bridge/...) have exited with their bridge by now.
        terminate([p for p in procs if p.kind == "middle"], sig=signal.SIGUSR2)
        terminate([p for p in procs if p.kind == "plant"])
        rec = [p for p in procs if p.kind == "recorder"]
        if rec and code == 0:
            try:
                rec[0].p.wait(30)
            except subprocess.TimeoutExpired:
                log("recorder did not finish writing within 30 s")
                why.append("recorder did not finish writing within 30 s")
                code = 1
            if rec[0].poll() not in (None, 0):
                log(f"recorder failed ({rec[0].describe_exit()}):\n" + rec[0].tail())
                why.append(f"recorder failed ({rec[0].describe_exit()})" + "".join(
                    f": {l}" for l in rec[0].tail(2).strip().splitlines() if l.strip() and not l.startswith("$ "))[:300])
                code = 1
        terminate(procs + sims)
        if live:
            live.update(procs, alive, loop_names, stopping=code != 0)
    except Interrupted:
        log("interrupted: stopping every process of the run")
        terminate(procs + sims)
        code = 130
        why.append("interrupted (SIGINT/SIGTERM to the launcher)")
    finally:
        signal.signal(signal.SIGINT, old_int)
        signal.signal(signal.SIGTERM, old_term)
        for p in procs + sims:
            p.log.close()
        alive.close()
        if not test_break("KEEP_SHM"):  # negative control: leave the run's /dev/shm files behind
            remove_run_shm(owned_shm)
            clean_domain_ports(domain)  # before the domain is free for another run
        lock.release()
        if not test_break("KEEP_SHM"):
            clean_shm(tool=False)  # this run's own files went with remove_run_shm and clean_domain_ports
    if not quiet:
        sys.stderr.write("\n")
    if unmatched_start:
        return code, None, True
    summary = None
    spath = os.path.join(out, "summary.json")
    if info["recording"] and (code != 0 or not os.path.exists(spath)):
        # A failed run still gets its summary: from the rows on disk (ncs-summarize), with the
        # launcher's reason (the recorder may be dead, or wrote its summary before the failure).
        if code == 0:
            why.append("the recorder wrote no summary.json")
        summarize(out, status="failed", reason="; ".join(why) or f"run failed (exit code {code})")
    if os.path.exists(spath):
        with open(spath) as f:
            summary = json.load(f)
        if not quiet:
            print_summary(summary)
        warn_incomplete_records(summary, info)
        timing = summary.get("timing", {})
        if timing.get("verdict") == "degraded":
            # Said even with --quiet: the emulator's own lateness must not pass for network delay.
            log(f"timing degraded: {timing.get('reason')} (the emulator's own lateness, not the scenario's network; "
                "docs/TOPICS.md, \"Timing\")")
        if code == 0 and summary.get("status", "ok") != "ok":
            log(f"run failed: {summary.get('reason')}")
            code = 1
    elif info["recording"]:
        log("no summary.json was written")
        code = code or 1
    if live:
        live.end(code, summary, why)
    times = wall.measure(out, [l["name"] for l in info["loops"]], began_ns, time.monotonic_ns()) if code == 0 else None
    if code == 0 and plot and summary:
        t_fig = time.monotonic()
        subprocess.run([PYTHON, data_path("tools", "plot.py"), out])
        if times:
            times["figures_s"] = time.monotonic() - t_fig
    if times:
        wall.write(out, times)
        if not quiet:
            log(wall.text(times))
    return code, summary, False
