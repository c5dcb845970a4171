"""The robot under load (label `stress`): the bridge on the simulated Kobuki base
(scenarios/section5_bridge.yaml) beside two CPU hogs (stress-ng --cpu 2) and a headless chromium
loading the run's live page again and again, as a user watching it would. The base keeps moving:
no watchdog stop, no guard trip, no feedback gap, no zero command mid-run; the run succeeds.

On this kind of machine (a kernel without preemption, in a virtual machine) a CPU now and then
runs nothing else for about 100 ms while chromium starts or ends (cyclictest at SCHED_FIFO 90 sees
the same stall beside the same load): the bridge's serial thread is then silent for longer than
the guard's hang timeout. The guard tells that apart from a hang (the thread is runnable, or asleep
in its own poll timeout, and got no CPU: docs/TOPICS.md, "The bridge under load") and says so in the
log; this test prints those lines. test_bridge_safety shows both sides of that rule on a starvation
made on purpose, and the fault matrix's bridge cases under the same hogs (test_fault_matrix's
stress entry) that the base still stops within 0.3 s when a unit dies.
"""
import os
import sys
import threading
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402
import test_live as tl  # noqa: E402
import test_stress as ts  # noqa: E402

BRIDGE = ts.BRIDGE


class Browser(threading.Thread):
    """Headless chromium loading the live page (its data polls included) again and again until stopped."""

    def __init__(self, url):
        super().__init__(daemon=True)
        self.url, self.loads, self.errors = url, 0, []
        self.quit = threading.Event()

    def run(self):
        while not self.quit.is_set():
            try:
                tl.dump_dom(self.url)
                self.loads += 1
            except AssertionError as e:  # the run ended under it: not this test's subject
                self.errors.append(str(e)[:300])

    def stop(self):
        self.quit.set()
        self.join(120)


class StressBridge(ts.Stress):
    test_realtime_keeps_its_timing_under_load = None

    def test_bridge_keeps_moving_under_load(self):
        out = self.scratch.sub("bridge")
        before = t.kworker_nice()
        p = t.start_launcher(BRIDGE, out, sets=["clock.duration=15"], extra=["--live", "0", "--live-keep", "0"])
        browser = None
        try:
            url, _ = tl.wait_url(p)
            browser = Browser(url)
            browser.start()
            r = t.finish_launcher(p, timeout=240)
        finally:
            if p.poll() is None:
                p.kill()
            if browser:
                browser.stop()
        with open(os.path.join(out, "logs", "bridge_qbot.log"), errors="replace") as f:
            log = f.read()
        guard = [ln for ln in log.splitlines() if "ncs-bridge-guard:" in ln and "serial thread" in ln]
        print(f"\n  chromium: {browser.loads} page loads ({len(browser.errors)} failed); guard: "
              + ("; ".join(ln.split("ncs-bridge-guard: ", 1)[1][:160] for ln in guard) or "no silence"), file=sys.stderr)
        print(f"  summary.json bridge_starved: {r.summary().get('bridge_starved', {})}", file=sys.stderr)
        self.assertEqual(r.returncode, 0, r.describe())
        # The guard raised the kernel's tty workers while it held the line, and put them back.
        self.assertRegex(log, r"ncs-bridge-guard: the kernel's unbound workers \(they move the serial line's bytes\) "
                              r"at nice -20 while the device is held")
        after = t.kworker_nice()
        self.assertEqual({q: n for q, n in after.items() if q in before and before[q] != n}, {},
                         "kernel workers left at another nice value than before the run")
        self.assert_hogs_ran(15, 0.5)  # two hogs and chromium share the two cores, below the loop
        self.assertGreater(browser.loads, 0, f"chromium never loaded the page: {browser.errors}")
        self.assert_fifo(out, ("bridge", "sensor", "uplink", "controller", "downlink", "actuator"))
        self.assertNotRegex(log, r"watchdog: no fresh input", "the bridge's watchdog stopped the base under load")
        self.assertNotRegex(log, r"hung: its serial thread was silent", "the guard took the bridge for hung")
        self.assertNotRegex(log, r"no feedback from the base for", "the bridge missed the base's feedback")
        # The base moved and kept moving: in the 3 s after the first command above 0.05 m/s (Case I
        # drives towards x_s = 1 m at up to 0.7 m/s then) the commanded speed never fell to zero.
        base = t.load(out, "qbot", "base")
        cmd, tt = base.col("speed_cmd"), base.col("t")
        first = next(i for i, v in enumerate(cmd) if abs(v) > 0.05)
        stops = [tt[i] for i in range(first, len(cmd)) if abs(cmd[i]) < 1e-3 and tt[i] < tt[first] + 3.0]
        self.assertEqual(stops, [], f"the base was commanded zero speed mid-run at t = {stops[:5]}")
        self.assertGreater(max(v for v in base.col("speed_meas") if v == v), 0.3)


if __name__ == "__main__":
    unittest.main(verbosity=2)
