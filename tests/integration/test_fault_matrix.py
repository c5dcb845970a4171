"""Fault matrix: every role of a loop is killed (SIGKILL), stopped (SIGSTOP) or terminated
(SIGTERM) at a random time of a running loop, in lockstep and in real time, and with the QBot
bridge (ncs-bridge-guard, the Kobuki base simulator on a pseudo-terminal); and with both channels
on a shared medium, its process (ncs-medium), in lockstep and with the bridge:

  - the launcher exits non-zero; its first failure line (`ncs: NAME failed (...)` or
    `ncs: NAME stopped answering`) and summary.json's reason name the faulted process and the
    fault, within the bound: 3 s in real time, clock.step_timeout + 1 s in lockstep;
  - no process of the run is left (checked before the test continues a stopped process), and
    none of the /dev/shm files its processes were seen to use (at least one was seen);
  - with the bridge, a fault on the control path: the base receives zero speed within 0.3 s of
    the fault and nothing but zero after that; the recorder (not on the control path: the loop runs
    on, and under load the bridge's watchdog may stop the base for a moment and let it go again,
    which is safe) must make the run fail, and the base receives zero within 0.3 s of the launcher's
    failure line and nothing but zero after that; zero speed for at least 1 s when the bridge dies.

Run folders have neutral names (case-N): a name in the launcher's output can only come from the
launcher's words. Negative controls (NegativeControls below) run the same checks against a launcher
or guard broken on purpose (NCS_TEST_BREAK_*, honoured only by a build with NCS_TEST_HOOKS) and
fail unless each check fires.

The seed of the random fault times is printed (NCS_FAULT_SEED=N repeats a run), and so is the
whole matrix as a table. NCS_FAULT_ONLY=mode:role:fault[,...] (fnmatch patterns: `bridge*:*:*`)
generates only those cases (and no negative controls unless NCS_FAULT_NEGATIVE=1).
NCS_FAULT_STRESS=N runs N CPU hogs (stress-ng --cpu N) beside every case (ctest label `stress`).
"""
import fnmatch
import os
import re
import random
import signal
import subprocess
import sys
import time
import unittest

import ncs_testlib as t

STEP_TIMEOUT = 5.0  # the scenarios' clock.step_timeout (the default)
ON_BUS = ["networks.bus.mac=fifo", "loops.*.uplink.network.medium=bus", "loops.*.downlink.network.medium=bus"]
MODES = {
    # mode: (scenario, overrides, roles)
    "lockstep": ("section5.yaml", ["clock.duration=200"],
                 ["plant", "sensor", "uplink", "controller", "downlink", "actuator", "recorder"]),
    "realtime": ("section5_realtime.yaml", ["clock.duration=30"],
                 ["plant", "sensor", "uplink", "controller", "downlink", "actuator", "recorder"]),
    "bridge": ("section5_bridge.yaml", ["clock.duration=30", "recording.transient=5"],
               ["bridge", "sensor", "uplink", "controller", "downlink", "actuator", "recorder"]),
    # Both channels on a shared medium (docs/NETWORKS.md): its process is on the control path too.
    "lockstep+medium": ("section5.yaml", ["clock.duration=200"] + ON_BUS, ["medium"]),
    "bridge+medium": ("section5_bridge.yaml", ["clock.duration=30", "recording.transient=5"] + ON_BUS, ["medium"]),
}
FAULTS = {"SIGKILL": signal.SIGKILL, "SIGSTOP": signal.SIGSTOP, "SIGTERM": signal.SIGTERM}
EXE = {"plant": "ncs-plant", "sensor": "ncs-sensor", "controller": "ncs-controller", "actuator": "ncs-actuator",
       "recorder": "ncs-record", "bridge": "ncs-bridge", "uplink": "ncs-channel", "downlink": "ncs-channel",
       "medium": "ncs-medium"}
# What the launcher's failure line must say of each fault.
FAULT_WORDS = {"SIGKILL": ("SIGKILL",), "SIGSTOP": ("stopped answering", "hung"), "SIGTERM": ("SIGTERM",)}
# The launcher's first failure line (tools/ncslib/supervise.py): the process it blames, and why.
FAILURE_LINE = re.compile(r"^ncs: (\S+)(?: \(pid \d+ under pid \d+\))? (failed \(.*|stopped answering.*)$", re.M)

SEED = int(os.environ.get("NCS_FAULT_SEED", str(int(time.time()) % 100000)))
ONLY = [p for p in os.environ.get("NCS_FAULT_ONLY", "").split(",") if p]
STRESS = int(os.environ.get("NCS_FAULT_STRESS", "0") or 0)
RESULTS = []


def selected(mode, role, fault):
    return not ONLY or any(fnmatch.fnmatchcase(f"{mode}:{role}:{fault}", p) for p in ONLY)


def target_pid(out, role):
    for pid, argv in t.run_processes(out):
        if os.path.basename(argv[0]) != EXE[role]:
            continue
        if role in ("uplink", "downlink") and role not in argv:
            continue
        return pid
    return None


commands = t.kobuki_commands


class Run:
    """What one faulted run left to check."""

    def __init__(self, mode, role, fault):
        self.mode, self.role, self.fault = mode, role, fault
        self.left_alive, self.left_run = [], []
        self.detect_ns = None


def cpu_ticks(pids):
    total = 0
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])  # utime + stime
        except (OSError, IndexError, ValueError):
            pass
    return total


def children_of(pid):
    kids = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        kids.append(int(d))
            except (OSError, IndexError, ValueError):
                pass
    return kids


class Hogs:
    """n CPU hogs (stress-ng --cpu n) beside the cases: stopped in every exit path (class cleanup,
    and stress-ng's own --timeout and parent-death signal should this process be killed)."""

    def __init__(self, n):
        def child():
            import ctypes
            ctypes.CDLL("libc.so.6").prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        self.n = n
        self.p = subprocess.Popen(["stress-ng", "--cpu", str(n), "--timeout", "1500s", "--quiet"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=child,
                                  start_new_session=True)

    def workers(self, timeout=10.0):
        deadline = time.time() + timeout
        while time.time() < deadline:
            w = children_of(self.p.pid)
            if len(w) >= self.n:
                return w
            time.sleep(0.05)
        raise AssertionError(f"stress-ng --cpu {self.n} has {len(children_of(self.p.pid))} workers")

    def stop(self):
        if self.p.poll() is None:
            try:
                os.killpg(self.p.pid, signal.SIGKILL)
            except OSError:
                pass
        self.p.wait()


class FaultMatrix(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.scratch = t.Scratch("faults")
        cls.addClassCleanup(cls.scratch.cleanup)
        cls.lock = t.HostLock(exclusive=True).acquire()  # wall-clock bounds: alone on the host
        cls.addClassCleanup(cls.lock.release)
        cls.rng = random.Random(SEED)
        cls.cases = 0
        cls.hogs = None
        if STRESS:
            cls.hogs = Hogs(STRESS)
            cls.addClassCleanup(cls.hogs.stop)
            cls.hogs.workers()
        print(f"\nfault matrix seed {SEED} (NCS_FAULT_SEED={SEED} repeats the fault times)"
              + (f", {STRESS} CPU hogs beside it" if STRESS else ""), file=sys.stderr)

    @classmethod
    def tearDownClass(cls):
        if RESULTS:
            lines = ["| mode | role | fault | at [s] | launcher exit after [s] | bound [s] | exit | base after fault |",
                     "|---|---|---|---|---|---|---|---|"]
            lines += ["| " + " | ".join(str(x) for x in r) + " |" for r in RESULTS]
            print("\n" + "\n".join(lines), file=sys.stderr)
            try:  # also kept in the build folder (ctest shows a passing test's output only with -V)
                name = "fault_matrix_stress.md" if STRESS else "fault_matrix.md"
                with open(os.path.join(t.BUILD, name), "w") as f:
                    f.write(f"seed {SEED}\n\n" + "\n".join(lines) + "\n")
            except OSError:
                pass

    # ------------------------------------------------------------ one faulted run
    def run_fault(self, mode, role, fault, env=None):
        """Starts the run, faults the role's process at a random moment of the running loop, waits
        for the launcher; returns a Run (the checks below judge it). env: extra environment of the
        launcher (the negative controls' NCS_TEST_BREAK_*)."""
        scen, sets, _ = MODES[mode]
        cls = type(self)
        cls.cases += 1
        out = self.scratch.sub(f"case-{cls.cases}")  # neutral: no role or fault in any path
        ticks0 = cpu_ticks(self.hogs.workers()) if self.hogs else 0
        run = Run(mode, role, fault)
        run.out = out
        e = t.env()
        e.update(env or {})
        p = t.start_launcher(t.scenario(scen), out, sets, env=e)
        procs_seen, pid = set(), None
        try:
            deadline = time.time() + 60
            while time.time() < deadline and pid is None:
                if p.poll() is not None:
                    self.fail(f"the launcher ended before the fault:\n{t.finish_launcher(p).describe()}")
                pid = target_pid(out, role)
                time.sleep(0.05)
            self.assertIsNotNone(pid, f"no {role} process appeared")
            # The loop runs once progress.json shows it (the recorder writes it); then a random moment.
            while time.time() < deadline and not os.path.exists(os.path.join(out, "progress.json")):
                if p.poll() is not None:
                    self.fail(f"the launcher ended before the loop ran:\n{t.finish_launcher(p).describe()}")
                time.sleep(0.05)
            # With the bridge, the loop runs once the base has been commanded to move (on a loaded
            # machine the first non-zero speed can come later than progress.json).
            cmd_log = os.path.join(out, "qbot_kobuki_commands.csv")
            while mode.startswith("bridge") and time.time() < deadline and \
                    not any(s != 0 for _, s in commands(cmd_log)):
                if p.poll() is not None:
                    self.fail(f"the launcher ended before the base moved:\n{t.finish_launcher(p).describe()}")
                time.sleep(0.05)
            run.at = 0.3 + self.rng.random() * 1.2
            t_end = time.time() + run.at
            while time.time() < t_end:
                procs_seen |= {q for q, _ in t.run_processes(out)}
                p.ncs_shm |= t.shm_mapped_by(t.run_processes(out))
                time.sleep(0.02)
            self.assertIsNone(p.poll(), "the run ended before the fault")
            procs_seen |= {q for q, _ in t.run_processes(out)}
            run.fault_ns = time.monotonic_ns()
            t_fault = time.time()
            os.kill(pid, FAULTS[fault])
            # Until the launcher exits: its first failure line is stamped when it appears (the
            # reference of the recorder's base check), the run's /dev/shm files are tracked.
            stderr_path, last_shm = p.ncs_files[3], 0.0
            while p.poll() is None and time.time() - t_fault < 60:
                if run.detect_ns is None:
                    with open(stderr_path) as f:
                        if FAILURE_LINE.search(f.read()):
                            run.detect_ns = time.monotonic_ns()
                if time.monotonic() - last_shm > 0.1:
                    last_shm = time.monotonic()
                    p.ncs_shm |= t.shm_mapped_by(t.run_processes(out))
                time.sleep(0.005)
            run.took = time.time() - t_fault
            run.r = t.finish_launcher(p, timeout=5)
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
        # What is left, before anything is continued: a stopped process the launcher forgot would
        # exit by itself once continued (PDEATHSIG), and nothing would be seen.
        run.left_alive = t.wait_gone(sorted(procs_seen), 5.0)
        run.left_run = t.run_processes(out)
        for q in set(run.left_alive) | {q for q, _ in run.left_run}:  # clean up after a failure only
            for sig in (signal.SIGKILL, signal.SIGCONT):
                try:
                    os.kill(q, sig)
                except OSError:
                    pass
        if self.hogs:
            self.assertIsNone(self.hogs.p.poll(), "stress-ng ended during the case")
            used = cpu_ticks(self.hogs.workers()) - ticks0
            self.assertGreater(used, 0, "the CPU hogs did not run during the case")
            run.hog_ticks = used
        return run

    # ------------------------------------------------------------ the checks (each raises AssertionError)
    def check_blame(self, run):
        """The launcher exits non-zero; its first failure line and summary.json's reason name the
        faulted process and the fault."""
        r = run.r
        self.assertNotEqual(r.returncode, 0, r.describe())
        self.assertNotIn("Traceback", r.stderr)
        m = FAILURE_LINE.search(r.stderr)
        self.assertIsNotNone(m, f"no failure line (`ncs: NAME failed` / `stopped answering`):\n{r.describe()}")
        blamed = m.group(1).split("/")[0]
        self.assertEqual(blamed, run.role, f"the launcher blames {m.group(1)}, not the {run.role}:\n{m.group(0)}")
        self.assertTrue(any(w in m.group(0) for w in FAULT_WORDS[run.fault]),
                        f"the failure line does not name the fault {run.fault}: {m.group(0)}")
        reason = r.summary().get("reason", "")
        first = reason.split("; ")[0]
        self.assertEqual(first.split(" ")[0].split("/")[0], run.role,
                         f"summary.json's reason blames another process than the {run.role}: {reason}")
        self.assertTrue(any(w in first for w in FAULT_WORDS[run.fault]),
                        f"summary.json's reason does not name the fault {run.fault}: {reason}")

    def check_bound(self, run):
        bound = STEP_TIMEOUT + 1.0 if run.mode.startswith("lockstep") else 3.0
        self.assertLessEqual(run.took, bound, f"the launcher took {run.took:.2f} s (bound {bound} s):\n{run.r.describe()}")

    def check_nothing_left(self, run):
        self.assertEqual(run.left_alive, [], "processes of the run still alive (checked before any SIGCONT)")
        self.assertEqual(run.left_run, [], "processes of the run still alive (checked before any SIGCONT)")

    def check_shm(self, run):
        owned = run.r.owned_shm
        self.assertTrue(owned, "no shared-memory file of the run was seen (tracking broken?)")
        left = sorted(f for f in owned if os.path.exists(os.path.join("/dev/shm", f)))
        self.assertEqual(left, [], f"shared-memory files of the run left in /dev/shm ({len(owned)} seen)")

    def check_base(self, run):
        fault_ns, role = run.fault_ns, run.role
        cmds = commands(os.path.join(run.out, "qbot_kobuki_commands.csv"))
        self.assertTrue(cmds, "the simulated base logged no command")
        self.assertTrue(any(s != 0 for ts, s in cmds if ts < fault_ns), "the base never moved before the fault")
        if role == "recorder":
            # Not on the control path: the loop runs on until the launcher has detected the loss
            # (at once for a death, after NCS_HANG_AFTER for a stop) and stopped the run.
            self.assertIsNotNone(run.detect_ns, "no failure line of the launcher was seen")
            ref, what = run.detect_ns, "the launcher's failure line"
        else:
            ref, what = fault_ns, "the fault"
        after = [(ts, s) for ts, s in cmds if ts >= ref]
        zeros = [ts for ts, s in after if s == 0]
        self.assertTrue(zeros, f"no zero-speed command after {what}")
        first_zero = (zeros[0] - ref) * 1e-9
        self.assertLessEqual(first_zero, 0.3, f"first zero command {first_zero:.3f} s after {what}")
        moving = [(ts - ref) * 1e-9 for ts, s in after if s != 0 and ts > zeros[0]]
        self.assertEqual(moving, [], f"non-zero commands after the first zero after {what} (s after it)")
        self.assertEqual(after[-1][1], 0, "the last command is not zero")
        held = (zeros[-1] - zeros[0]) * 1e-9
        if role == "bridge":
            self.assertGreaterEqual(held, 1.0, f"zero speed was commanded for only {held:.2f} s after the bridge died")
        return f"zero {first_zero * 1e3:.0f} ms after {'detection' if role == 'recorder' else 'fault'}, held {held:.1f} s"

    # ------------------------------------------------------------ one case of the matrix
    def run_case(self, mode, role, fault):
        run = self.run_fault(mode, role, fault)
        bound = STEP_TIMEOUT + 1.0 if mode.startswith("lockstep") else 3.0
        base = "-"
        try:
            if mode.startswith("bridge"):
                base = self.check_base(run)
        finally:
            RESULTS.append((mode, role, fault, f"{run.at:.2f}", f"{run.took:.2f}", f"{bound:.0f}",
                            run.r.returncode, base))
        self.check_blame(run)
        self.check_bound(run)
        self.check_nothing_left(run)
        self.check_shm(run)


class NegativeControls(FaultMatrix):
    """Each check of the matrix, run against a launcher or guard broken on purpose, must fire; the
    breaks are NCS_TEST_BREAK_* switches of a build with NCS_TEST_HOOKS (tools/ncslib/paths.py
    test_break, bridge/guard_main.cpp)."""

    def expect_failure(self, check, run, words):
        with self.assertRaises(AssertionError, msg=f"{check.__name__} passed on a broken run") as cm:
            check(run)
        self.assertIn(words, str(cm.exception), f"{check.__name__} failed for another reason: {cm.exception}")
        print(f"\n  negative control: {check.__name__} fired: {str(cm.exception).splitlines()[0][:160]}", file=sys.stderr)

    @classmethod
    def tearDownClass(cls):
        pass  # the matrix's table is FaultMatrix's

    def setUp(self):
        self.assertTrue(os.path.exists(os.path.join(t.BUILD, "ncs-test-hooks")),
                        "the build has no test hooks (configure with -DNCS_TEST_HOOKS=ON)")

    def test_blame_and_shm_checks_fire(self):
        """A launcher that blames the wrong process, and one that leaves the run's /dev/shm files."""
        before = set(os.listdir("/dev/shm"))
        try:
            run = self.run_fault("realtime", "sensor", "SIGKILL",
                                 env={"NCS_TEST_BREAK_BLAME": "1", "NCS_TEST_BREAK_KEEP_SHM": "1"})
            self.expect_failure(self.check_blame, run, "blames")
            self.expect_failure(self.check_shm, run, "left in /dev/shm")
        finally:  # the files the broken launcher left
            from ncslib.shm import _remove, used_shm_files
            used = used_shm_files()
            _remove([f for f in set(os.listdir("/dev/shm")) - before if f not in used])

    def test_nothing_left_check_fires(self):
        """A launcher that forgets a stopped process (it would exit by itself once continued)."""
        run = self.run_fault("realtime", "sensor", "SIGSTOP", env={"NCS_TEST_BREAK_LEAVE_HUNG": "1"})
        self.expect_failure(self.check_nothing_left, run, "still alive")

    def test_base_check_fires(self):
        """A guard that does not stop the base when its bridge dies."""
        run = self.run_fault("bridge", "bridge", "SIGKILL", env={"NCS_TEST_BREAK_GUARD_ZERO": "1"})
        self.expect_failure(self.check_base, run, "zero")


def _add(mode, role, fault):
    setattr(FaultMatrix, f"test_{mode.replace('+', '_')}_{role}_{fault}", lambda self: self.run_case(mode, role, fault))


for _mode, (_s, _o, _roles) in MODES.items():
    for _role in _roles:
        for _fault in FAULTS:
            if selected(_mode, _role, _fault):
                _add(_mode, _role, _fault)


def load_tests(loader, tests, pattern):
    """The matrix's own cases (FaultMatrix) and, unless NCS_FAULT_ONLY selects a part of the
    matrix, the negative controls (NegativeControls' own tests, not the inherited cases)."""
    suite = unittest.TestSuite()
    suite.addTests(loader.loadTestsFromTestCase(FaultMatrix))
    if not ONLY or os.environ.get("NCS_FAULT_NEGATIVE") == "1":
        suite.addTests(NegativeControls(n) for n in ("test_blame_and_shm_checks_fire",
                                                      "test_nothing_left_check_fires", "test_base_check_fires"))
    if not suite.countTestCases():
        raise SystemExit(f"NCS_FAULT_ONLY={','.join(ONLY)} selects no case")
    return suite


if __name__ == "__main__":
    unittest.main(verbosity=2)
