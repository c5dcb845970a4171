"""Safety of the QBot bridge beyond the fault matrix (test_fault_matrix.py), against the Kobuki
base simulator on a pseudo-terminal:

  - two runs on one device: the second is refused before anything moves, naming the device and
    the pid holding it; ncs-bridge started by hand on that device is refused too; the first run
    goes on undisturbed;
  - the guard dies (SIGKILL of ncs-bridge-guard): the bridge stops the base itself (zero speed
    within 0.3 s) and the launcher fails naming the bridge;
  - the launcher dies (SIGKILL): every process of the run follows it, and the base receives zero
    speed within 0.3 s;
  - the machine starves the bridge's serial thread (runnable, no CPU: a SCHED_FIFO thread above it
    on its CPU) for 0.3 s, twice the guard's hang timeout: the guard says so and does not take it
    for hung, the base goes on moving; for 0.8 s, past the guard's --starve-timeout (0.5 s): the
    guard kills the bridge and the base is at zero within 0.3 s of that timeout (the negative
    control: starvation is not a licence to hang). A stopped bridge (SIGSTOP, state T) is still a
    hang after 0.15 s: test_fault_matrix's bridge:bridge:SIGSTOP.
"""
import os
import re
import signal
import subprocess
import sys
import time
import unittest

import ncs_testlib as t

SCEN = "section5_bridge.yaml"
SETS = ["clock.duration=30", "recording.transient=5"]


commands = t.kobuki_commands

# A SCHED_FIFO busy loop on one CPU for a while: python3 -c HOG CPU PRIORITY SECONDS.
HOG = ("import os, sys, time\n"
       "os.sched_setaffinity(0, {int(sys.argv[1])})\n"
       "os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(sys.argv[2])))\n"
       "end = time.monotonic() + float(sys.argv[3])\n"
       "while time.monotonic() < end:\n"
       "    pass\n")


def serial_thread(pid):
    """The tid of the bridge's serial thread (named ncs-serial)."""
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{tid}/comm") as f:
                if f.read().strip() == "ncs-serial":
                    return int(tid)
        except OSError:
            pass
    raise AssertionError(f"ncs-bridge (pid {pid}) has no thread named ncs-serial")


class BridgeSafety(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.scratch = t.Scratch("bridge-safety")
        cls.lock = t.HostLock(exclusive=True).acquire()

    @classmethod
    def tearDownClass(cls):
        cls.lock.release()
        cls.scratch.cleanup()

    def start_moving(self, name):
        out = self.scratch.sub(name)
        p = t.start_launcher(t.scenario(SCEN), out, SETS)
        found = t.wait_for_processes(out, ["ncs-bridge-guard", "ncs-bridge"], timeout=60)
        log = os.path.join(out, "qbot_kobuki_commands.csv")
        deadline = time.time() + 30
        while time.time() < deadline and not any(s != 0 for _, s in commands(log)):
            if p.poll() is not None:
                self.fail(t.finish_launcher(p).describe())
            time.sleep(0.05)
        self.assertTrue(any(s != 0 for _, s in commands(log)), "the base never moved")
        return p, out, found, log

    def assert_zero_after(self, log, t_ns, within=0.3):
        cmds = commands(log)
        after = [(ts, s) for ts, s in cmds if ts >= t_ns]
        zeros = [ts for ts, s in after if s == 0]
        self.assertTrue(zeros, "no zero-speed command after the fault")
        first = (zeros[0] - t_ns) * 1e-9
        self.assertLessEqual(first, within, f"first zero {first:.3f} s after the fault")
        self.assertEqual([s for ts, s in after if ts > zeros[0] and s != 0], [], "non-zero commands after the stop")
        return first

    def test_second_run_on_the_same_device_is_refused(self):
        p, out, found, log = self.start_moving("first")
        try:
            with open(out.rstrip("/") + ".stderr") as f:
                domain = re.search(r"\bdomain (\d+)\b", f.read()).group(1)
            device = f"/tmp/ncs-kobuki-{domain}-qbot"
            self.assertTrue(os.path.exists(device), device)
            t0 = time.time()
            r = t.run_launcher(t.scenario(SCEN), self.scratch.sub("second"),
                               SETS + [f"loops.qbot.bridge.device={device}"], timeout=60)
            took = time.time() - t0
            print(f"\n  second run refused after {took:.1f} s: exit {r.returncode}", file=sys.stderr)
            self.assertNotEqual(r.returncode, 0, r.describe())
            self.assertIn(device, r.stderr)
            self.assertIn(f"in use by pid {found['ncs-bridge-guard']}", r.stderr, r.describe())
            # ncs-bridge by hand, without the guard: refused the same way (flock + TIOCEXCL).
            b = subprocess.run([os.path.join(t.BIN, "ncs-bridge"), "--scenario",
                                os.path.join(out, "scenario.resolved.yaml"), "--domain", "230", "--loop", "qbot",
                                "--out", out + "-by-hand", "--set", f"loops.qbot.bridge.device={device}"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=60, env=t.env())
            self.assertNotEqual(b.returncode, 0, b.stdout)
            self.assertIn("in use by pid", b.stdout)
            self.assertIsNone(p.poll(), "the first run was disturbed")
        finally:
            p.send_signal(signal.SIGINT)
            r1 = t.finish_launcher(p, timeout=60)
        self.assertEqual(r1.returncode, 130, r1.describe())
        self.assertEqual(commands(log)[-1][1], 0, "the first run's base was not left at zero")

    def test_guard_death_stops_the_base(self):
        before = t.kworker_nice()
        p, out, found, log = self.start_moving("guard")
        raised = {q: n for q, n in t.kworker_nice().items() if q in before and before[q] != n}
        try:
            t_ns = time.monotonic_ns()
            os.kill(found["ncs-bridge-guard"], signal.SIGKILL)
            r = t.finish_launcher(p, timeout=60)
        finally:
            if p.poll() is None:
                p.kill()
        first = self.assert_zero_after(log, t_ns)
        print(f"\n  guard killed: zero speed {first * 1e3:.0f} ms later; launcher exit {r.returncode}", file=sys.stderr)
        self.assertNotEqual(r.returncode, 0, r.describe())
        self.assertIn("bridge/qbot", r.stderr)
        self.assertEqual(t.run_processes(out), [])
        # The killed guard could not put the kernel's tty workers back: the launcher did, from its file.
        self.assertTrue(raised, "the guard did not raise the kernel's tty workers (SCHED_FIFO run)")
        self.assertFalse(os.path.exists(f"/tmp/ncs-tty-workers-{found['ncs-bridge-guard']}"))
        after = t.kworker_nice()
        self.assertEqual({q: n for q, n in after.items() if q in before and before[q] != n}, {},
                         "kernel workers left raised after the guard was killed")

    def test_launcher_death_stops_the_base(self):
        p, out, found, log = self.start_moving("launcher")
        pids = [q for q, _ in t.run_processes(out)]
        t_ns = time.monotonic_ns()
        p.kill()
        p.wait()
        left = t.wait_gone(pids, 10.0)
        first = self.assert_zero_after(log, t_ns)
        print(f"\n  launcher killed: zero speed {first * 1e3:.0f} ms later; {len(pids)} processes gone", file=sys.stderr)
        self.assertEqual(left, [], "processes of the run outlived the launcher")
        for f in p.ncs_files[:2]:
            f.close()
        # The launcher could not clean up after itself: its shared-memory files go with clean-shm.
        subprocess.run([t.PYTHON, t.LAUNCHER, "clean-shm"], env=t.env(), stdout=subprocess.DEVNULL)
        # The simulator (a child of the launcher too) is gone, and so is its link.
        self.assertEqual([q for q, a in t.ncs_processes() if "kobuki" in " ".join(a) and out in " ".join(a)], [])

    def starve(self, out, found, seconds):
        """Pins the serial thread to CPU 0 and runs a SCHED_FIFO 65 busy loop there (above the serial
        thread's 60, below the guard's 70) for `seconds`; the simulated base (another machine, in
        truth) goes to CPU 1 so that its feedback goes on. Returns the loop's start (CLOCK_MONOTONIC ns)."""
        self.assertGreaterEqual(os.cpu_count(), 2, "this test needs two CPUs")
        sim = [q for q, a in t.run_processes(out) if os.path.basename(a[0]) == "ncs-kobuki-sim"]
        self.assertTrue(sim, "the simulated base's process was not found")
        for tid in os.listdir(f"/proc/{sim[0]}/task"):
            os.sched_setaffinity(int(tid), {1})
        os.sched_setaffinity(serial_thread(found["ncs-bridge"]), {0})
        t0 = time.monotonic_ns()
        subprocess.run([t.PYTHON, "-c", HOG, "0", "65", str(seconds)], check=True, timeout=30)
        return t0

    def guard_lines(self, out):
        with open(os.path.join(out, "logs", "bridge_qbot.log"), errors="replace") as f:
            return [ln for ln in f.read().splitlines() if "ncs-bridge-guard:" in ln]

    def test_a_starved_bridge_is_not_taken_for_hung(self):
        p, out, found, log = self.start_moving("starved")
        try:
            t0 = self.starve(out, found, 0.3)
            # Until the base logged a command 0.6 s after the starvation began (what follows it).
            deadline = time.time() + 30
            while not any(ts > t0 + 600_000_000 for ts, _ in commands(log)) and time.time() < deadline:
                if p.poll() is not None:
                    break
                time.sleep(0.02)
            self.assertIsNone(p.poll(), "the run ended during the starvation")
        finally:
            p.send_signal(signal.SIGINT)
            r = t.finish_launcher(p, timeout=60)
        lines = self.guard_lines(out)
        print("\n  " + "\n  ".join(ln[:200] for ln in lines if "serial thread" in ln), file=sys.stderr)
        self.assertEqual(r.returncode, 130, r.describe())
        self.assertTrue([ln for ln in lines if "starved, not hung" in ln], lines)
        self.assertTrue([ln for ln in lines if "silent for" in ln and "state R" in ln], lines)
        self.assertFalse([ln for ln in lines if " hung: its serial thread was silent" in ln], lines)
        starved = r.summary().get("bridge_starved", {}).get("bridge/qbot", {})
        self.assertGreaterEqual(starved.get("episodes", 0), 1, f"summary.json: {starved}")
        self.assertGreater(starved.get("longest_ms", 0), 250, f"summary.json: {starved}")
        # The base moved on after the starvation, and no zero came from a watchdog in between.
        cmds = commands(log)
        after = [s for ts, s in cmds if t0 < ts < t0 + 600_000_000]
        self.assertTrue(after and all(s != 0 for s in after), f"commands in the 0.6 s from the starvation: {after}")

    def test_a_bridge_starved_past_the_starve_timeout_is_killed(self):
        p, out, found, log = self.start_moving("starved-long")
        try:
            t0 = self.starve(out, found, 0.8)
            r = t.finish_launcher(p, timeout=60)
        finally:
            if p.poll() is None:
                p.kill()
        lines = self.guard_lines(out)
        self.assertNotEqual(r.returncode, 0, r.describe())
        self.assertTrue([ln for ln in lines if "starved, not hung" in ln], lines)
        self.assertTrue([ln for ln in lines if " hung: its serial thread was silent" in ln], lines)
        first = self.assert_zero_after(log, t0 + 500_000_000)
        print(f"\n  starved 0.8 s: zero speed {first * 1e3:.0f} ms after the starve timeout", file=sys.stderr)
        self.assertIn("bridge/qbot", r.stderr)


if __name__ == "__main__":
    unittest.main(verbosity=2)
