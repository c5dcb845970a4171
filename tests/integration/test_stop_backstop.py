#!/usr/bin/python3
"""What ends a run's processes when their own stop cannot (the hazard: SCHED_FIFO processes pinned
to one CPU, a thread of one of them never yielding; every other thread of that priority on that
CPU, the exit of a killed process included, then waits for ever).

1. A unit whose main thread never sees its stop signal ends itself 10 s after the signal and says
   so (common/dds_process.cpp; NCS_TEST_BREAK_IGNORE_STOP: the signal is not passed on to the
   main thread). Negative control: with the self-exit off as well (NCS_TEST_BREAK_NO_SELF_EXIT) it
   is still alive 13 s after the signal.
2. The launcher's terminate() (tools/ncslib/procs.py) ends a process that a SCHED_FIFO
   spinner on its CPU starves: it demotes the process to normal scheduling before SIGKILL.
   Negative control: without the demotion the killed process is still there when terminate()
   gives up (its wait is bounded: it never hangs the launcher).
Needs root (SCHED_FIFO), as CI runs; both controls run real processes."""
import os
import signal
import subprocess
import sys
import time
import types
import unittest

import ncs_testlib as t
from ncslib import procs  # noqa: E402  (ncs_testlib puts tools/ on the path)
from ncslib.domains import DomainLock  # noqa: E402

SCENARIO = os.path.join(t.SCENARIOS, "section5_realtime.yaml")
SENSOR = os.path.join(t.BIN, "ncs-sensor")
MESSAGE = "still running 10 s after the stop signal"


def alive(pid):
    """Whether pid exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def sig_mask(pid, field):
    """The signal mask `field` (SigCgt: caught, SigIgn: ignored) of /proc/pid/status, as an int."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1], 16)
    except OSError:
        pass
    return 0


def has(pid, field, sig):
    return bool(sig_mask(pid, field) >> (sig - 1) & 1)


def wait_for(cond, timeout, step=0.05):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(step)
    return cond()


class SelfExit(t.RunTestCase):
    SCRATCH = "stop-backstop"

    def start_sensor(self, name, env_extra, domain):
        """ncs-sensor of Section V alone (its peers never come: it waits for them, its main thread
        looping as it does in a run), started with the break switches in env_extra."""
        out = self.scratch.sub(name)
        os.makedirs(out, exist_ok=True)
        log = open(os.path.join(out, "sensor.log"), "w")
        env = dict(os.environ, **env_extra)
        p = subprocess.Popen([SENSOR, "--scenario", SCENARIO, "--domain", str(domain), "--out", out,
                              "--loop", "qbot", "--set", "clock.startup_timeout=120"],
                             stdout=log, stderr=subprocess.STDOUT, env=env)
        self.addCleanup(self.kill, p, log)
        return p, os.path.join(out, "sensor.log")

    @staticmethod
    def kill(p, log):
        if p.poll() is None:
            p.kill()
        p.wait()
        log.close()

    def test_unit_ends_itself_when_its_stop_is_never_seen(self):
        if not os.access(SENSOR, os.X_OK):
            raise AssertionError(f"{SENSOR} is not built: build first (tools/ncs build)")
        if not os.path.exists(os.path.join(t.BUILD, "ncs-test-hooks")):
            raise AssertionError("this build has no test hooks (NCS_TEST_HOOKS=OFF): the negative controls cannot run")
        lock = DomainLock()
        self.addCleanup(lock.release)
        ports = t.PortOrphans()
        self.addCleanup(ports.remove, "test_stop_backstop")
        pos, pos_log = self.start_sensor("self-exit", {"NCS_TEST_BREAK_IGNORE_STOP": "1"}, lock.domain)
        neg, neg_log = self.start_sensor("no-self-exit", {"NCS_TEST_BREAK_IGNORE_STOP": "1",
                                                           "NCS_TEST_BREAK_NO_SELF_EXIT": "1"}, lock.domain)
        # Both up: their stop handlers installed (SIGTERM caught), waiting for their peers.
        for p, path in ((pos, pos_log), (neg, neg_log)):
            self.assertTrue(wait_for(lambda: has(p.pid, "SigCgt", signal.SIGTERM) or p.poll() is not None, 20)
                            and p.poll() is None, f"{path}: the sensor never installed its stop handler:\n" + open(path).read())
        t0 = time.monotonic()
        for p in (pos, neg):
            p.send_signal(signal.SIGTERM)
        # The stop is not seen: neither has ended 5 s after the signal (else the switch did nothing).
        self.assertFalse(wait_for(lambda: pos.poll() is not None or neg.poll() is not None, 5),
                         "a sensor ended within 5 s of SIGTERM although its stop was ignored: the break switch is broken")
        self.assertTrue(wait_for(lambda: pos.poll() is not None, 10), "the sensor did not end itself 15 s after SIGTERM")
        took = time.monotonic() - t0
        self.assertEqual(pos.returncode, 3, open(pos_log).read()[-2000:])
        self.assertGreater(took, 9.0)
        self.assertIn(MESSAGE, open(pos_log).read())
        # Negative control: no self-exit, still there 13 s after the signal.
        self.assertTrue(wait_for(lambda: time.monotonic() - t0 > 13, 15))
        self.assertIsNone(neg.poll(), "negative control: the sensor without self-exit ended anyway")
        self.assertNotIn(MESSAGE, open(neg_log).read())


class Starved(unittest.TestCase):
    """terminate() against a SCHED_FIFO 50 spinner on CPU `cpu`, the process to stop sleeping at
    SCHED_FIFO 50 on the same CPU and ignoring SIGTERM (only SIGKILL ends it, and its exit needs
    that CPU)."""

    def setUp(self):
        self.assertEqual(os.geteuid(), 0, "needs root (SCHED_FIFO), as CI runs")
        self.cpu = (os.cpu_count() or 1) - 1
        self.procs = []
        self.addCleanup(self.cleanup)

    def start(self, cmd):
        def setup():
            os.sched_setaffinity(0, {self.cpu})
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
        p = subprocess.Popen(cmd, preexec_fn=setup)
        self.procs.append(p)
        return p

    def cleanup(self):
        for p in self.procs:  # the spinner first: it is running, SIGKILL ends it at once
            if p.poll() is None:
                try:
                    os.sched_setscheduler(p.pid, os.SCHED_OTHER, os.sched_param(0))
                except OSError:
                    pass
                p.kill()
        for p in self.procs:
            p.wait()

    def run_terminate(self, demote):
        # The stubborn one first (ignored signals stay ignored across exec), then the spinner.
        stubborn = self.start(["/bin/sh", "-c", "trap '' TERM USR1; exec sleep 600"])
        self.assertTrue(wait_for(lambda: has(stubborn.pid, "SigIgn", signal.SIGTERM), 5))  # before the spinner takes the CPU
        spinner = self.start([t.PYTHON, "-c", "while True: pass"])
        self.assertTrue(wait_for(lambda: alive(spinner.pid), 5))
        proc = types.SimpleNamespace(name="stubborn", p=stubborn, poll=stubborn.poll)
        saved = procs.demote
        if not demote:
            procs.demote = lambda p: None
        try:
            t0 = time.monotonic()
            procs.terminate([proc], grace=0.5)
            took = time.monotonic() - t0
        finally:
            procs.demote = saved
        return stubborn, spinner, took

    def test_terminate_ends_a_starved_process(self):
        stubborn, spinner, took = self.run_terminate(demote=True)
        self.assertIsNotNone(stubborn.poll(), "terminate() returned with the starved process still there")
        self.assertEqual(stubborn.returncode, -signal.SIGKILL)
        self.assertLess(took, 9.0, "terminate() gave up instead of ending the process")
        self.assertIsNone(spinner.poll())  # the spinner was there all along

    def test_negative_control_without_demotion(self):
        stubborn, spinner, took = self.run_terminate(demote=False)
        self.assertIsNone(stubborn.poll(), "negative control: the killed process ended although its CPU was taken")
        self.assertGreater(took, 9.0)  # terminate() waited its bound (10 s after SIGKILL) and returned
        self.assertLess(took, 30.0)


if __name__ == "__main__":
    unittest.main(verbosity=2)
