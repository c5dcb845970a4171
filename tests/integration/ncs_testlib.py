"""Shared helpers of the integration tests: run the launcher and ncs-sim, load and compare
the recorded CSVs, list the processes of a run, snapshot /dev/shm.

Environment: NCS_BUILD_DIR (binaries in $NCS_BUILD_DIR/bin, honoured by the launcher),
NCS_ROOT (the repository). Both default to this checkout and its build/ folder. The launcher
is always started with NCS_NO_BUILD=1 (no rebuild from inside a test). NCS_KEEP_OUTPUT=1
keeps the run folders under /tmp/ncs-integ-*.
"""
import csv
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import unittest
import time

ROOT = os.environ.get("NCS_ROOT") or os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BUILD = os.environ.get("NCS_BUILD_DIR") or os.path.join(ROOT, "build")
BIN = os.path.join(BUILD, "bin")
LAUNCHER = os.path.join(ROOT, "tools", "ncs")
PYTHON = "/usr/bin/python3"
SCENARIOS = os.path.join(ROOT, "scenarios")
sys.path.insert(0, os.path.join(ROOT, "tools"))
from ncslib.shm import shm_files_of  # noqa: E402  (the launcher's own /proc scanner)

class PortOrphans:
    """The Fast DDS port files (/dev/shm/fastrtps_port*) a test class's own helper participants
    (intruders, example units started by the test, not by the launcher) leave when they exit
    after the run's launcher has cleaned its domain: snapshot at the start, remove() at the end
    takes away those created meanwhile that no live process holds, and says so."""

    def __init__(self):
        self.before = set(os.listdir("/dev/shm"))

    def remove(self, who):
        from ncslib.shm import _remove, used_shm_files
        used = used_shm_files()
        new = [f for f in set(os.listdir("/dev/shm")) - self.before
               if (f[4:] if f.startswith("sem.") else f).startswith("fastrtps_port") and f not in used]
        if new:
            _remove(new)
            print(f"\n  {who}: removed {len(new)} port file(s) its helper participants left: {', '.join(sorted(new))}",
                  file=sys.stderr)
        return new


# Files every loop of a run records (common/records.cpp, write_csv).
SIGNALS = ("state", "measurement", "measurement_q", "command", "command_q", "input", "telemetry")


def is_timing_column(name):
    """Wall-clock stamps (sensor_ns, send_ns, recv_ns) and the controller's measured step_ns
    differ from run to run; every other column must match."""
    return name.endswith("_ns")


def scenario(name):
    return os.path.join(SCENARIOS, name)


def env():
    e = dict(os.environ)
    e["NCS_BUILD_DIR"] = BUILD
    e["NCS_ROOT"] = ROOT
    e["NCS_NO_BUILD"] = "1"  # the build is done before the tests run; never rebuild from a test
    return e


class HostLock:
    """Host-wide lock between these integration tests (ctest -j runs them in parallel): real-time
    runs take it exclusively, so that no lockstep run (which uses every core it can get) competes
    with their 100 Hz loop; everything else shares it."""

    PATH = "/tmp/ncs-integ-host.lock"

    def __init__(self, exclusive=False):
        self.exclusive, self.file = exclusive, None

    def acquire(self):
        import fcntl
        self.file = open(self.PATH, "a")
        t0 = time.time()
        fcntl.flock(self.file, fcntl.LOCK_EX if self.exclusive else fcntl.LOCK_SH)
        waited = time.time() - t0
        if waited > 1.0:
            sys.stderr.write(f"[waited {waited:.0f} s for {self.PATH}]\n")
        return self

    def release(self):
        if self.file:
            self.file.close()
            self.file = None


class Scratch:
    """A temporary folder under /tmp, removed at the end unless NCS_KEEP_OUTPUT is set."""

    def __init__(self, prefix):
        self.path = tempfile.mkdtemp(prefix=f"ncs-integ-{prefix}-")

    def sub(self, name):
        return os.path.join(self.path, name)

    def cleanup(self):
        if os.environ.get("NCS_KEEP_OUTPUT"):
            sys.stderr.write(f"[kept {self.path}]\n")
        else:
            shutil.rmtree(self.path, ignore_errors=True)


# ---------------------------------------------------------------- running
class Result:
    def __init__(self, cmd, out, returncode, stdout, stderr, seconds, owned_shm=None):
        self.cmd, self.out, self.returncode = cmd, out, returncode
        self.stdout, self.stderr, self.seconds = stdout, stderr, seconds
        self.owned_shm = owned_shm if owned_shm is not None else set()

    @property
    def domain(self):
        """The DDS domain from the launcher's start line ('..., domain N, output DIR')."""
        m = re.search(r"\bdomain (\d+)\b", self.stderr)
        return int(m.group(1)) if m else None

    def summary(self):
        with open(os.path.join(self.out, "summary.json")) as f:
            return json.load(f)

    def describe(self):
        return (f"$ {' '.join(self.cmd)}\nexit {self.returncode} after {self.seconds:.1f} s\n"
                f"--- stderr (tail) ---\n{self.stderr[-4000:]}\n--- stdout (tail) ---\n{self.stdout[-2000:]}")


def launcher_cmd(scenario_path, out, sets=(), extra=()):
    cmd = [PYTHON, LAUNCHER, "run", scenario_path, "--out", out, "--no-plot", "--quiet"]
    for s in sets:
        cmd += ["--set", s]
    return cmd + list(extra)


def start_launcher(scenario_path, out, sets=(), extra=(), new_session=False, env=None):
    """Starts `ncs run` in the background; stdout/stderr go to files in the out dir's parent.
    env: the launcher's environment (default: env())."""
    cmd = launcher_cmd(scenario_path, out, sets, extra)
    base = out.rstrip("/")
    so, se = open(base + ".stdout", "w"), open(base + ".stderr", "w")
    p = subprocess.Popen(cmd, stdout=so, stderr=se, env=env or globals()["env"](), start_new_session=new_session)
    p.ncs_cmd, p.ncs_out, p.ncs_files, p.ncs_t0 = cmd, out, (so, se, base + ".stdout", base + ".stderr"), time.time()
    p.ncs_shm = set()
    return p


def stop_process(p, sig=signal.SIGTERM, grace=5.0):
    """Sends sig to a subprocess, waits up to grace seconds, then kills it."""
    p.send_signal(sig)
    try:
        p.wait(grace)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()


def finish_launcher(p, timeout=240.0, track_shm=True):
    """Waits for a launcher started with start_launcher, watching the /dev/shm files its
    processes map while it runs; returns a Result."""
    deadline = time.time() + timeout
    while p.poll() is None:
        if track_shm:
            p.ncs_shm |= shm_mapped_by(run_processes(p.ncs_out))
        if time.time() > deadline:
            stop_process(p, signal.SIGINT, 30)
            break
        time.sleep(0.1)
    so, se, sop, sep = p.ncs_files
    so.close()
    se.close()
    with open(sop) as f:
        stdout = f.read()
    with open(sep) as f:
        stderr = f.read()
    return Result(p.ncs_cmd, p.ncs_out, p.returncode, stdout, stderr, time.time() - p.ncs_t0, p.ncs_shm)


def run_launcher(scenario_path, out, sets=(), extra=(), timeout=240.0, track_shm=True):
    """`ncs run SCENARIO --out OUT --no-plot --quiet [--set ...]`, waited for."""
    return finish_launcher(start_launcher(scenario_path, out, sets, extra), timeout, track_shm)


def run_sim(scenario_path, out, sets=()):
    """The in-process reference run (ncs-sim) into out."""
    cmd = [os.path.join(BIN, "ncs-sim"), scenario_path, "--out", out, "--quiet"]
    for s in sets:
        cmd += ["--set", s]
    t0 = time.time()
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env(), timeout=120)
    return Result(cmd, out, p.returncode, p.stdout, p.stderr, time.time() - t0)


# ---------------------------------------------------------------- records
class Table:
    """One CSV file: header and float columns."""

    def __init__(self, path):
        self.path = path
        with open(path, newline="") as f:
            text = f.read()
        # A killed recorder may leave a last line without its newline: a partial row, ignored.
        self.partial = not text.endswith("\n") and "\n" in text
        r = csv.reader(text[:text.rfind("\n") + 1].splitlines())
        self.header = next(r)
        self.rows = [[float(x) for x in row] for row in r if row]

    def __len__(self):
        return len(self.rows)

    def col(self, name):
        i = self.header.index(name)
        return [row[i] for row in self.rows]

    def last(self, name):
        return self.col(name)[-1]


def load(run_dir, loop, signal_name):
    return Table(os.path.join(run_dir, loop, signal_name + ".csv"))


def loops_of(run_dir):
    return sorted(d for d in os.listdir(run_dir) if os.path.isfile(os.path.join(run_dir, d, "state.csv")))


class Comparison:
    def __init__(self):
        self.max_diff = 0.0
        self.where = None        # (loop, signal, column, row k) of the largest difference
        self.problems = []       # structural differences (missing files, row counts, headers)
        self.values = 0          # number of compared values

    def ok(self, tol):
        return not self.problems and self.max_diff <= tol

    def __str__(self):
        s = f"max |difference| {self.max_diff:.3g} over {self.values} values"
        if self.where:
            s += " at loop {}, {}.csv column {} row {}".format(*self.where)
        if self.problems:
            s += "; " + "; ".join(self.problems[:10])
        return s


def compare_runs(a, b, loops=None, signals=SIGNALS):
    """Compares every recorded column (except *_ns stamps) of two run folders, sample by sample.
    NaN equals NaN; a NaN against a number counts as an infinite difference."""
    c = Comparison()
    loops = loops if loops is not None else sorted(set(loops_of(a)) | set(loops_of(b)))
    if not loops:
        c.problems.append(f"no loops recorded in {a} or {b}")
    for loop in loops:
        for sig in signals:
            pa, pb = (os.path.join(d, loop, sig + ".csv") for d in (a, b))
            if not (os.path.exists(pa) and os.path.exists(pb)):
                c.problems.append(f"{loop}/{sig}.csv missing in {a if not os.path.exists(pa) else b}")
                continue
            ta, tb = Table(pa), Table(pb)
            if ta.header != tb.header:
                c.problems.append(f"{loop}/{sig}.csv headers differ: {ta.header} vs {tb.header}")
                continue
            if len(ta) != len(tb):
                c.problems.append(f"{loop}/{sig}.csv has {len(ta)} rows vs {len(tb)}")
            if len(ta) == 0:
                c.problems.append(f"{loop}/{sig}.csv is empty")
            cols = [i for i, h in enumerate(ta.header) if not is_timing_column(h)]
            for ra, rb in zip(ta.rows, tb.rows):
                for i in cols:
                    x, y = ra[i], rb[i]
                    if math.isnan(x) and math.isnan(y):
                        d = 0.0
                    elif math.isnan(x) or math.isnan(y):
                        d = math.inf
                    else:
                        d = abs(x - y)
                    c.values += 1
                    if d > c.max_diff:
                        c.max_diff = d
                        c.where = (loop, sig, ta.header[i], int(ra[0]))
    return c


def loop_summary(summary, name):
    for l in summary["loops"]:
        if l["name"] == name:
            return l
    raise KeyError(f"no loop {name} in summary.json (loops: {[l['name'] for l in summary['loops']]})")


# ---------------------------------------------------------------- processes and shared memory
def processes():
    """(pid, argv) of every process on the host."""
    out = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                argv = [a.decode(errors="replace") for a in f.read().split(b"\0") if a]
        except OSError:
            continue
        if argv:
            out.append((int(pid), argv))
    return out


def ncs_processes(marker=None):
    """Emulator processes (an executable named ncs-*), optionally only those whose command
    line contains marker (e.g. the run's out dir)."""
    found = []
    for pid, argv in processes():
        if not os.path.basename(argv[0]).startswith("ncs-"):
            continue
        if marker is not None and not any(marker in a for a in argv):
            continue
        found.append((pid, argv))
    return found


def run_processes(out):
    """Every process of the run writing to out: the units get the resolved scenario in out
    (`--scenario OUT/scenario.resolved.yaml`), the recorder `--out OUT`."""
    marker = out.rstrip("/") + "/"
    res = []
    for pid, argv in ncs_processes():
        if any(a == out or a.startswith(marker) for a in argv):
            res.append((pid, argv))
    return res


def wait_for_processes(out, names, timeout=60.0):
    """Waits until a process of the run with each of the given executable names exists; returns
    {name: pid}."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        found = {}
        for pid, argv in run_processes(out):
            found.setdefault(os.path.basename(argv[0]), pid)
        if all(n in found for n in names):
            return found
        time.sleep(0.05)
    raise AssertionError(f"processes {names} of the run in {out} did not appear within {timeout} s "
                         f"(seen: {run_processes(out)})")


def pgrep(pattern):
    """pids from `pgrep -f pattern`."""
    p = subprocess.run(["pgrep", "-f", pattern], stdout=subprocess.PIPE, text=True)
    return [int(x) for x in p.stdout.split()]


def shm_files(prefix="fast"):
    """Names of the Fast DDS files in /dev/shm (fastrtps_*, fast_datasharing_*; sem.fastrtps_*)."""
    try:
        return {f for f in os.listdir("/dev/shm") if f.startswith(prefix) or f.startswith("sem." + prefix)}
    except OSError:
        return set()


def shm_mapped_by(procs):
    """/dev/shm files the given processes map or hold open (/proc/PID/maps and /proc/PID/fd:
    Fast DDS keeps a segment's `_el` lock file open, not mapped)."""
    return shm_files_of(pid for pid, _ in procs)


def wait_gone(pids, timeout=10.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        alive = [p for p in pids if os.path.exists(f"/proc/{p}") and not _zombie(p)]
        if not alive:
            return []
        time.sleep(0.05)
    return alive


def _zombie(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


def kworker_nice():
    """{pid: nice} of the kernel's unbound workers (kworker/u*), which move a serial line's bytes
    (ncs-bridge-guard raises them while it holds the device)."""
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/comm") as f:
                if f.read().startswith("kworker/u"):
                    out[int(d)] = os.getpriority(os.PRIO_PROCESS, int(d))
        except OSError:
            pass
    return out


def kobuki_commands(path):
    """(mono_ns, speed_mm_s) of every BaseControl the simulated base logged (ncs-kobuki-sim --log)."""
    rows = []
    try:
        with open(path) as f:
            for line in f:
                parts = line.strip().split(",")
                if len(parts) >= 2 and parts[0].isdigit():
                    rows.append((int(parts[0]), int(parts[1])))
    except OSError:
        pass
    return rows


class RunTestCase(unittest.TestCase):
    """A test class that runs the emulator: for the whole class it holds the host lock (shared,
    or EXCLUSIVE for real-time runs that need the machine to themselves) and a scratch folder
    named SCRATCH (removed afterwards unless NCS_KEEP_OUTPUT=1)."""
    SCRATCH = "run"
    EXCLUSIVE = False

    @classmethod
    def setUpClass(cls):
        cls.host = HostLock(exclusive=cls.EXCLUSIVE).acquire()
        cls.scratch = Scratch(cls.SCRATCH)

    @classmethod
    def tearDownClass(cls):
        cls.scratch.cleanup()
        cls.host.release()


class TwoHosts:
    """Host B: a network namespace of its own (a `sleep` started with `unshare -n`), joined to
    this one (host A) by a veth pair on 10.213.<net>.0/24 (A .1, B .2) with multicast routed
    through it, so that discovery crosses the pair. Use it as a context manager; `nsb` is the
    command prefix that runs a program on host B. Needs root (the tests run in a namespace)."""

    def __init__(self, net, name):
        self.net, self.name, self.sleeper = net, name, None

    def __enter__(self):
        self.sleeper = subprocess.Popen(["unshare", "-n", "sleep", "600"])
        try:
            pid = str(self._wait_netns())
            self.nsb = ["nsenter", "-t", pid, "-n"]
            a, b = f"{self.name}A", f"{self.name}B"
            for c in (["ip", "link", "add", a, "type", "veth", "peer", "name", b, "netns", pid],
                      ["ip", "addr", "add", f"10.213.{self.net}.1/24", "dev", a],
                      ["ip", "link", "set", a, "up", "multicast", "on"],
                      self.nsb + ["ip", "link", "set", "lo", "up"],
                      self.nsb + ["ip", "addr", "add", f"10.213.{self.net}.2/24", "dev", b],
                      self.nsb + ["ip", "link", "set", b, "up", "multicast", "on"],
                      ["ip", "route", "add", "239.0.0.0/8", "dev", a],
                      self.nsb + ["ip", "route", "add", "239.0.0.0/8", "dev", b]):
                subprocess.run(c, check=True)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc):
        if self.sleeper:
            self.sleeper.kill()
            self.sleeper.wait()
        subprocess.run(["ip", "link", "del", f"{self.name}A"], stderr=subprocess.DEVNULL)
        subprocess.run([LAUNCHER, "clean-shm"], stdout=subprocess.DEVNULL, env=env())
        return False

    def _wait_netns(self):
        """The sleeper's pid once it runs in a network namespace other than ours (unshare, then exec)."""
        mine = os.readlink("/proc/self/ns/net")
        for _ in range(250):
            try:
                with open(f"/proc/{self.sleeper.pid}/comm") as f:
                    comm = f.read().strip()
                if os.readlink(f"/proc/{self.sleeper.pid}/ns/net") != mine and comm == "sleep":
                    return self.sleeper.pid
            except OSError:
                pass
            time.sleep(0.02)
        raise AssertionError("host B's network namespace did not come up")


def _allow_core():
    import resource
    resource.setrlimit(resource.RLIMIT_CORE, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))


def crash_report(proc, cwd):
    """A process that died of a signal leaves a core in its working folder (kernel.core_pattern
    `core`, the rlimit set at its start): the stacks of its threads from gdb, or "" without a core."""
    cores = sorted(f for f in os.listdir(cwd) if f == "core" or f.startswith("core."))
    if proc.returncode is None or proc.returncode >= 0 or not cores or not shutil.which("gdb"):
        return ""
    exe = next(a for a in proc.args if a.startswith(BIN))
    g = subprocess.run(["gdb", "-batch", "-ex", "thread apply all bt 20", exe, os.path.join(cwd, cores[-1])],
                       capture_output=True, text=True, timeout=120)
    return f"\n--- {os.path.basename(exe)} died of signal {-proc.returncode}; its threads (gdb):\n" + g.stdout[-6000:]


def _exit_or_stop(p, timeout):
    """p's exit code, or a text saying it was still running after `timeout` s (then stopped)."""
    try:
        return p.wait(timeout)
    except subprocess.TimeoutExpired:
        stop_process(p)
        return f"still running after {timeout} s (then SIGTERM: {p.returncode})"


def run_split(resolved, out, nsb, domain, on_b, on_a=(), units_out=False):
    """One run split over two hosts: the recorder, `on_a` (e.g. the medium: (exe, args)) and the
    plant on host A, `on_b` ((exe, args) of the middle units) on host B (the `nsb` prefix). Once
    the plant is done, the middle units get SIGUSR2, as the launcher sends them ("the run is
    over"), and the recorder ends by itself. Returns None when every process ended with 0, else
    what went wrong, with the processes' log and the stacks of any process that crashed (each
    runs in a folder of its own under `out`, where a core lands)."""
    common = ["--scenario", resolved, "--domain", str(domain), "--loop", "qbot"]
    os.makedirs(out, exist_ok=True)
    procs, cwds = [], []
    with open(os.path.join(out, "procs.log"), "w") as log:
        def start(prefix, exe, extra, record_out):
            cwds.append(os.path.join(out, "cwd", f"{len(procs)}-{exe}"))
            os.makedirs(cwds[-1], exist_ok=True)
            procs.append(subprocess.Popen(prefix + [os.path.join(BIN, exe)] + common + list(extra) +
                                          (["--out", out] if record_out else []), stdout=log,
                                          stderr=subprocess.STDOUT, cwd=cwds[-1], preexec_fn=_allow_core))
        try:
            start([], "ncs-record", [], True)
            for exe, extra in on_b:
                start(nsb, exe, extra, units_out)
            for exe, extra in on_a:
                start([], exe, extra, True)
            start([], "ncs-plant", [], units_out)
            plant, recorder, middle = procs[-1], procs[0], procs[1:-1]
            rc = plant.wait(120)
            for p in middle:
                p.send_signal(signal.SIGUSR2)
            # A recorder that never heard the failed plant waits for it: the launcher would stop it.
            rcs = [_exit_or_stop(p, 30) for p in middle] + [_exit_or_stop(recorder, 30 if rc == 0 else 10)]
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                    p.wait()
    if rc == 0 and not any(rcs):
        return None
    with open(os.path.join(out, "procs.log")) as f:
        problem = f"plant exit {rc}, others {rcs}\n" + f.read()[-4000:]
    for p, cwd in zip(procs, cwds):
        problem += crash_report(p, cwd)
    return problem
