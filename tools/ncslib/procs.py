"""The processes of a run: starting one with its log (Proc), their alive records (AlivePipe),
their state, scheduling and threads, and stopping them (terminate). Knows nothing of scenarios."""
import ctypes
import os
import re
import signal
import shutil
import subprocess
import time

from .paths import log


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
    code, sent before it holds the base at zero; 'S' from ncs-bridge-guard: its bridge's serial thread
    was starved, not hung, arg is the silence in ms). A process whose records stop while it still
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
        self.starved = {}  # guard pid -> the silences (ms) of its bridge's serial thread that were starvation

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
            elif kind == ord("S"):
                self.starved.setdefault(pid, []).append(arg)
        self.buf = self.buf[n:]

    def wait(self, timeout, ending=()):
        """Reads records for up to `timeout` s; returns as soon as one of the pids `ending` said 'E'
        (it is about to exit: the caller looks again soon) or a guard sent a new 'X' (one it had
        already sent does not cut the wait short again: no busy loop while the run stops)."""
        import select
        deadline = time.monotonic() + timeout
        failed_before = len(self.child_failed)
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return
            ready, _, _ = select.select([self.r], [], [], left)
            if not ready:
                return
            self.read()
            if len(self.child_failed) > failed_before or any(pid in self.ended for pid in ending):
                return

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


def kernel_stacks(pid, frames=6):
    """One line per thread of a live process, from /proc (instant, unlike gdb, and what gdb cannot
    give for a thread in state D): its tid, name, state, wchan and innermost kernel frames (the
    kernel stack needs root). [] when the process is gone."""
    out = []
    try:
        tids = sorted(os.listdir(f"/proc/{pid}/task"), key=int)
    except OSError:
        return out
    for tid in tids:
        d = f"/proc/{pid}/task/{tid}"

        def read(name):
            try:
                with open(f"{d}/{name}", errors="replace") as f:
                    return f.read()
            except OSError:
                return ""
        stat = read("stat")
        state = stat.rsplit(")", 1)[1].split()[0] if ")" in stat else "?"
        stack = [ln.split(" ", 1)[-1].split("+")[0] for ln in read("stack").splitlines()[:frames]]
        out.append(f"{tid} {read('comm').strip()!r} state {state}, wchan {read('wchan').strip() or '-'}"
                   + (f", kernel stack {' < '.join(stack)}" if stack else ""))
    return out


def user_stacks(pid, timeout=20.0):
    """Every thread's call stack of a live process (gdb, as root or with ptrace allowed), or ''.
    The evidence of a hang that wchan alone does not give: which lock the main thread waits for,
    and who holds it."""
    gdb = shutil.which("gdb")
    if not gdb:
        return ""
    try:
        r = subprocess.run([gdb, "-p", str(pid), "-batch", "-nx", "-ex", "set pagination off",
                            "-ex", "thread apply all bt 24"], capture_output=True, text=True, timeout=timeout)
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return r.stdout if "Thread " in r.stdout else ""


def stack_summary(stacks, frames=6):
    """gdb's 'thread apply all bt' in one line per thread: its name and innermost functions."""
    out = []
    for block in re.split(r"\n(?=Thread \d+ )", stacks.strip()):
        lines = block.splitlines()
        if not lines or not lines[0].startswith("Thread "):
            continue
        name = re.search(r'"([^"]*)"\)?:?\s*$', lines[0])
        fns = []
        for l in lines[1:]:
            m = re.match(r"#\d+\s+(?:0x[0-9a-f]+ in )?(.+?) \(", l)
            if m:
                fns.append(m.group(1)[-70:])
        # The innermost call (what it waits in), then the named callers (libc's internals and
        # the stripped middleware's unnamed frames say nothing).
        named = [f for f in fns[1:] if f != "??" and not f.startswith("_")]
        out.append(f"{name.group(1) if name else '?'}: " + " < ".join((fns[:1] + named)[:frames]))
    return out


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
