"""The bridge on the simulated Kobuki base beside two CPU hogs (label stress-bridge, registered with
the CMake option NCS_STRESS_BRIDGE, off by default: on the 2-core CI VM the bridge's serial thread
is now and then silent for 150 ms under the hogs, at SCHED_FIFO 60 with its guard at 70, and the
guard takes it for hung: docs/TESTING.md, "Known failures"). The base keeps moving: no watchdog
stop, no guard trip, no feedback gap.
"""
import glob
import os
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402
import test_stress as ts  # noqa: E402

BRIDGE = ts.BRIDGE


class StressBridge(ts.Stress):
    test_realtime_keeps_its_timing_under_load = None

    def test_bridge_keeps_moving_under_load(self):
        """The bridge on the simulated base beside the two hogs, with the live view serving the page.
        (With a headless chromium loading the page again and again beside them, the guard still takes
        the bridge for hung now and then: docs/TOPICS.md, "Timing", and the closing note of the
        real-time issue.)"""
        out = self.scratch.sub("bridge")
        r = t.run_launcher(BRIDGE, out, sets=["clock.duration=12"], extra=["--live", "0", "--live-keep", "0"])
        self.assertEqual(r.returncode, 0, r.describe())
        self.assert_hogs_ran(12, 1.2)
        self.assert_fifo(out, ("bridge", "sensor", "uplink", "controller", "downlink", "actuator"))
        with open(glob.glob(os.path.join(out, "logs", "bridge_*.log"))[0], errors="replace") as f:
            log = f.read()
        self.assertNotRegex(log, r"watchdog: no fresh input", "the bridge's watchdog stopped the base under load")
        self.assertNotRegex(log, r"hung: its serial thread was silent", "the guard took the bridge for hung")
        self.assertNotRegex(log, r"no feedback from the base for", "the bridge missed the base's feedback")
        # The base moved and kept moving: in the 3 s after the first command above 0.05 m/s (Case I
        # drives towards x_s = 1 m at up to 0.7 m/s then) the commanded speed never fell to zero.
        base = t.load(out, "qbot", "base")
        cmd, ts = base.col("speed_cmd"), base.col("t")
        first = next(i for i, v in enumerate(cmd) if abs(v) > 0.05)
        stops = [ts[i] for i in range(first, len(cmd)) if abs(cmd[i]) < 1e-3 and ts[i] < ts[first] + 3.0]
        self.assertEqual(stops, [], f"the base was commanded zero speed mid-run at t = {stops[:5]}")
        self.assertGreater(max(v for v in base.col("speed_meas") if v == v), 0.3)



if __name__ == "__main__":
    unittest.main(verbosity=2)
