"""Shared networks (issue 16, docs/NETWORKS.md), through the reference run ncs-sim:

- scenarios/shared_bus.yaml: six Section V loops on one 125 kbit/s priority bus at 100 Hz. With the
  Case II logarithmic quantizers every loop converges (to the same neighbourhood of x_s as Case II
  alone) and the bus carries everything (utilization ~0.5, no drop); with raw doubles the offered load exceeds the bus (utilization > 1), the queue
  fills and frames drop, and the loops that lose arbitration end farther from the set point.
- utilization in summary.json equals the sum of the frame times in media/<bus>.csv over the run time.
- every MAC (fifo, priority, tdma, csma): the channel delivers each frame at the step its medium
  delay gives (k + round(medium_delay / T)), never earlier, and two runs give identical files.
- a scenario naming a medium that does not exist is refused naming the field; `tools/ncs run`
  refuses a shared medium over DDS with a clear message instead of ignoring it.
"""
import csv
import json
import os
import subprocess
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

BUS = t.scenario("shared_bus.yaml")
RAW = ["loops.*.uplink.quantizer.kind=none", "loops.*.downlink.quantizer.kind=none"]


def frames(run_dir, medium="bus"):
    with open(os.path.join(run_dir, "media", medium + ".csv"), newline="") as f:
        return list(csv.DictReader(f))


def rows(run_dir, loop, signal):
    with open(os.path.join(run_dir, loop, signal + ".csv"), newline="") as f:
        return list(csv.DictReader(f))


class SharedBus(t.RunTestCase):
    SCRATCH = "shared-bus"

    def sim(self, name, sets=(), scenario=BUS):
        d = self.scratch.sub(name)
        r = t.run_sim(scenario, d, list(sets))
        self.assertEqual(r.returncode, 0, r.describe())
        return d, r.summary()

    def test_log_quantizers_fit_on_the_bus_and_every_loop_converges(self):
        d, s = self.sim("log")
        (m,) = s["media"]
        print(f"\n  logarithmic: utilization {m['utilization']:.3f}, drops {m['drops']}, queue delay p99 "
              f"{m['queue_delay_p99'] * 1e3:.3f} ms, final errors "
              f"{[round(l['final_error'], 5) for l in s['loops']]}", file=sys.stderr)
        self.assertEqual(len(s["loops"]), 6)
        self.assertGreater(m["utilization"], 0.40)
        self.assertLess(m["utilization"], 0.65)  # the estimate: ~53 %
        self.assertEqual(m["drops"], 0)
        self.assertEqual(m["waiting_at_end"], 0)
        # Case II alone (section5.yaml, its own ideal channels) ends in the logarithmic quantizers' limit
        # cycle around x_s; on the bus every frame leaves within half a period, so each loop ends the same.
        _, alone = self.sim("alone", scenario=t.scenario("section5.yaml"))
        for loop in s["loops"]:
            self.assertLess(loop["final_error"], 0.1, f"loop {loop['name']} did not converge")
            self.assertAlmostEqual(loop["final_error"], alone["loops"][0]["final_error"], places=12)
        # utilization = sum of frame times / run time
        fr = frames(d)
        self.assertEqual(len(fr), m["frames"])
        busy = sum(int(f["frame_bits"]) for f in fr) / m["bit_rate"]
        self.assertAlmostEqual(m["utilization"], busy / m["run_time"], places=12)
        self.assertAlmostEqual(m["run_time"], 20.01, places=9)  # 2001 steps of 10 ms
        # the payload is the quantizer's symbol bits: the channel's own count of bits sent
        for loop in s["loops"]:
            for direction in ("uplink", "downlink"):
                pc = m["per_channel"][f"{loop['name']}.{direction}"]
                self.assertEqual(pc["payload_bits"], loop[direction]["bits_sent"], f"{loop['name']}.{direction}")

    def test_raw_doubles_overload_the_bus(self):
        _, log = self.sim("log-ref")
        d, s = self.sim("raw", RAW)
        (m,) = s["media"]
        print(f"\n  raw doubles: utilization {m['utilization']:.3f}, drops {m['drops']}, queue delay p99 "
              f"{m['queue_delay_p99'] * 1e3:.3f} ms, final errors "
              f"{[round(l['final_error'], 5) for l in s['loops']]}", file=sys.stderr)
        self.assertGreater(m["utilization"], 1.0)  # the estimate: ~137 %
        self.assertGreater(m["drops"], 0)
        self.assertGreater(m["drops_by_cause"].get("queue_full", 0), 0)
        # every frame is 128 + 47 (uplink) or 64 + 47 (downlink) bits
        self.assertEqual({int(f["frame_bits"]) for f in frames(d)}, {175, 111})
        worst_raw = max(l["final_error"] for l in s["loops"])
        worst_log = max(l["final_error"] for l in log["loops"])
        self.assertGreater(worst_raw, worst_log)
        self.assertGreater(m["queue_delay_p99"], log["media"][0]["queue_delay_p99"])

    def check_delivery_steps(self, d, T=0.01):
        """Each delivered frame reaches the receiver at k + round(medium_delay / T), not before."""
        checked = 0
        by_channel = {}
        for f in frames(d):
            by_channel.setdefault(f["channel"], []).append(f)
        for channel, fs in by_channel.items():
            loop, direction = channel.split(".")
            sig = rows(d, loop, "measurement_q" if direction == "uplink" else "command_q")
            src = [int(r["source_k"]) for r in sig]
            for f in fs:
                if f["fate"] != "delivered":
                    continue
                k = int(f["k"])
                arrive = k + round((float(f["finish"]) - float(f["offer"])) / T)
                if arrive >= len(src):
                    continue
                for j in range(k, arrive) if k > 0 else ():  # source_k 0 also marks the initial value
                    self.assertNotEqual(src[j], k, f"{channel} k={k} delivered at {j} before its arrival {arrive}")
                self.assertGreaterEqual(src[arrive], k, f"{channel} k={k} not delivered at {arrive}")
                checked += 1
        return checked

    def test_every_mac_delivers_on_its_schedule_and_is_deterministic(self):
        base = ["clock.duration=2"]
        macs = {"fifo": [], "priority": [], "csma": ["networks.bus.propagation=0.00005"],
                "tdma": ["networks.bus.slot=0.0015"]}
        for mac, extra in macs.items():
            with self.subTest(mac=mac):
                sets = base + [f"networks.bus.mac={mac}", "networks.bus.bit_rate=50000"] + extra
                d1, s1 = self.sim(f"{mac}-1", sets)
                d2, _ = self.sim(f"{mac}-2", sets)
                c = t.compare_runs(d1, d2)
                self.assertFalse(c.problems, f"{mac}: {c}")
                self.assertEqual(c.max_diff, 0.0, f"{mac}: two runs differ: {c}")
                with open(os.path.join(d1, "media", "bus.csv")) as a, open(os.path.join(d2, "media", "bus.csv")) as b:
                    self.assertEqual(a.read(), b.read(), f"{mac}: the schedules differ")
                n = self.check_delivery_steps(d1)
                self.assertGreater(n, 300, f"{mac}: too few delivered frames checked")
                delays = [float(f["start"]) - float(f["offer"]) for f in frames(d1) if f["fate"] == "delivered"]
                self.assertGreater(max(delays), 0.0, f"{mac}: no frame ever waited at 50 kbit/s")
                print(f"\n  {mac}: utilization {s1['media'][0]['utilization']:.3f}, drops {s1['media'][0]['drops']}, "
                      f"collisions {s1['media'][0]['collisions']}, {n} deliveries checked", file=sys.stderr)
                if mac == "csma":
                    self.assertGreater(s1["media"][0]["collisions"], 0)

    def test_unknown_medium_is_refused_naming_the_field(self):
        d = self.scratch.sub("bad")
        r = t.run_sim(BUS, d, ["loops.0.uplink.network.medium=nope"])
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("loops[0].uplink.network.medium", r.stderr)
        self.assertIn("expected the name of a medium under 'networks:' (bus)", r.stderr)
        r = t.run_sim(BUS, d, ["networks.bus.mac=token-ring"])
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("mac: expected one of fifo, priority, tdma, csma", r.stderr)

    def test_the_launcher_refuses_a_shared_medium_over_dds(self):
        d = self.scratch.sub("dds")
        r = t.run_launcher(BUS, d, ["clock.duration=1"])
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("networks.bus", r.stderr)
        self.assertIn("ncs compare --sim", r.stderr)
        self.assertEqual(t.run_processes(d), [])


if __name__ == "__main__":
    unittest.main()
