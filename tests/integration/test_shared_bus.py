"""Shared networks (docs/NETWORKS.md), through the reference run ncs-sim:

- scenarios/shared_bus.yaml: six Section V loops on one 125 kbit/s priority bus at 100 Hz. With the
  Case II logarithmic quantizers every loop converges (to the same neighbourhood of x_s as Case II
  alone) and the bus carries everything (utilization ~0.5, no drop); with raw doubles the offered load exceeds the bus (utilization > 1), the queue
  fills and frames drop, and the loops that lose arbitration end farther from the set point.
- utilization in summary.json equals the sum of the frame times in media/<bus>.csv over the run time.
- every MAC (fifo, priority, tdma, csma, round_robin, fdma, switched; wireless in test_wireless.py): the channel delivers each frame at the step its medium
  delay gives (k + round(medium_delay / T)), never earlier, and two runs give identical files.
- a scenario naming a medium that does not exist is refused naming the field.
- over DDS the medium is its own process (ncs-medium): in lockstep, three loops on one bus record
  exactly what ncs-sim records for every MAC (signals and the frame file), wireless included (two
  loops of scenarios/wireless_qbot.yaml, positions bound to the state); in real time it releases
  frames on the wall clock, one at a time, and drops when its queue is full; killed, the run fails;
  secured (DDS Security), it has its own identity with only its topics and still equals ncs-sim.
"""
import csv
import os
import re
import subprocess
import sys
import time
import unittest

import yaml

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

BUS = t.scenario("shared_bus.yaml")
RAW = ["loops.*.uplink.quantizer.kind=none", "loops.*.downlink.quantizer.kind=none"]
# switched: one controller port for every loop (uplinks out by it, downlinks in by it), so that
# the loops contend for its links and its output queue.
CENTRAL = ["loops.*.uplink.network.port_to=ctl", "loops.*.downlink.network.port_from=ctl"]


def bus_with(loops, scratch):
    """scenarios/shared_bus.yaml with `loops` copies of its loop instead of six."""
    with open(BUS) as f:
        doc = yaml.safe_load(f)
    doc["loops"][0]["replicate"] = loops
    os.makedirs(scratch, exist_ok=True)
    path = os.path.join(scratch, f"shared_bus_{loops}.yaml")
    with open(path, "w") as f:
        yaml.safe_dump(doc, f, sort_keys=False)
    return path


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
        # estimated from the frame sizes: 6 x (2 x 47 + 15.5) bits / 1250 bits a period, ~53 %
        self.assertLess(m["utilization"], 0.65)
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
        self.assertGreater(m["utilization"], 1.0)  # estimated: 6 x (2 x 47 + 192) bits / 1250 bits a period, ~137 %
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
                "tdma": ["networks.bus.slot=0.0015"], "round_robin": [], "fdma": [], "switched": CENTRAL}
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
                sent = [f for f in frames(d1) if f["fate"] == "delivered"]
                delays = [float(f["start"]) - float(f["offer"]) for f in sent]
                if mac == "fdma":
                    self.check_bands(sent, 50000)
                else:
                    self.assertGreater(max(delays), 0.0, f"{mac}: no frame ever waited at 50 kbit/s")
                if mac == "switched":  # store and forward: two links and the switch's latency at least
                    for f in sent:
                        self.assertGreaterEqual(float(f["finish"]) - float(f["start"]),
                                                2 * int(f["frame_bits"]) / 50000 + 5e-6 - 1e-12, f"switched: {f}")
                if mac == "round_robin":  # one frame at a time, and the token passes between two
                    ordered = sorted(sent, key=lambda f: float(f["start"]))
                    for a, b in zip(ordered, ordered[1:]):
                        self.assertGreaterEqual(float(b["start"]), float(a["finish"]) + 48 / 50000 - 1e-12,
                                                f"round_robin: {b['channel']} k={b['k']} started before the token came")
                print(f"\n  {mac}: utilization {s1['media'][0]['utilization']:.3f}, drops {s1['media'][0]['drops']}, "
                      f"collisions {s1['media'][0]['collisions']}, {n} deliveries checked", file=sys.stderr)
                if mac == "csma":
                    self.assertGreater(s1["media"][0]["collisions"], 0)

    def check_bands(self, sent, bit_rate):
        """fdma: every channel sends on a band of bit_rate / channels: each frame lasts its bits over
        that, a channel's frames never overlap, and different channels' frames do (at once)."""
        channels = sorted({f["channel"] for f in sent})
        band = bit_rate / len(channels)
        for f in sent:
            self.assertAlmostEqual(float(f["finish"]) - float(f["start"]), int(f["frame_bits"]) / band, places=9)
        for c in channels:
            mine = sorted((float(f["start"]), float(f["finish"])) for f in sent if f["channel"] == c)
            for a, b in zip(mine, mine[1:]):
                self.assertGreaterEqual(b[0], a[1] - 1e-12, f"fdma: {c} sent two frames at once")
        spans = sorted((float(f["start"]), float(f["finish"])) for f in sent)
        self.assertTrue(any(b[0] < a[1] for a, b in zip(spans, spans[1:])), "fdma: no two channels ever sent at once")

    def test_unknown_medium_is_refused_naming_the_field(self):
        d = self.scratch.sub("bad")
        r = t.run_sim(BUS, d, ["loops.0.uplink.network.medium=nope"])
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("loops[0].uplink.network.medium", r.stderr)
        self.assertIn("expected the name of a medium under 'networks:' (bus)", r.stderr)
        r = t.run_sim(BUS, d, ["networks.bus.mac=token-ring"])
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("mac: expected one of fifo, priority, tdma, csma, round_robin, fdma, switched", r.stderr)
        r = t.run_sim(BUS, d, ["networks.bus.mac=switched", "loops.0.uplink.network.port_to=qbot0.plant"])
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("loops[0].uplink.network.port_to", r.stderr)
        self.assertIn("expected another port than port_from ('qbot0.plant')", r.stderr)
        # an external channel (the user's own program) cannot take part in the medium's exchange
        r = t.run_launcher(BUS, d, ["loops.0.uplink.external=true"])
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("uplink.network.medium", r.stderr)
        self.assertIn("expected no shared medium on an external channel", r.stderr)
        self.assertEqual(t.run_processes(d), [])

    def dds(self, name, sets=(), scenario=BUS):
        d = self.scratch.sub(name)
        r = t.run_launcher(scenario, d, list(sets))
        self.assertEqual(r.returncode, 0, r.describe())
        self.assertEqual(t.run_processes(d), [], "processes left behind")
        return d, r.summary()

    def assert_dds_equals_sim(self, name, sets, scenario, medium):
        """Lockstep over DDS records exactly what ncs-sim computes: every loop signal, the medium's
        frame file byte for byte and its summary; the medium ran as its own process and reported
        like every unit. Returns the DDS run's summary."""
        ref, sref = self.sim(f"sim-{name}", sets, scenario)
        d, s = self.dds(f"dds-{name}", sets, scenario)
        c = t.compare_runs(d, ref)
        m = s["media"][0]
        print(f"\n  {name} over DDS vs ncs-sim: {c}; frames {m['frames']}, utilization {m['utilization']:.3f}, "
              f"drops {m['drops_by_cause']}, collisions or failed attempts {m['collisions']}", file=sys.stderr)
        self.assertFalse(c.problems, f"{name}: {c}")
        self.assertEqual(c.max_diff, 0.0, f"{name}: {c}")
        with open(os.path.join(d, "media", medium + ".csv")) as a, open(os.path.join(ref, "media", medium + ".csv")) as b:
            self.assertEqual(a.read(), b.read(), f"{name}: the medium's schedule differs from ncs-sim's")
        self.assertEqual(s["media"], sref["media"], f"{name}: summaries differ")
        self.assertGreater(m["frames"], 300)
        for loop in s["loops"]:
            self.assertIn(f"medium:{medium}", loop["processes"], loop["name"])
        return s

    def test_lockstep_over_dds_equals_ncs_sim_for_every_mac(self):
        """The medium as its own process (ncs-medium) between the channel processes of three loops:
        for each MAC the lockstep run over DDS records exactly what ncs-sim computes, loop signals
        and the medium's frame file byte for byte; raw doubles on a slow fifo bus add drops."""
        base = ["clock.duration=1", "networks.bus.bit_rate=50000"]
        three = bus_with(3, self.scratch.sub("scenarios"))
        macs = {"priority": [], "fifo": ["networks.bus.mac=fifo"], "csma": ["networks.bus.mac=csma", "networks.bus.propagation=0.00005"],
                "tdma": ["networks.bus.mac=tdma", "networks.bus.slot=0.0015"],
                "round_robin": ["networks.bus.mac=round_robin"], "fdma": ["networks.bus.mac=fdma"],
                "switched": ["networks.bus.mac=switched"] + CENTRAL,
                "fifo-raw": ["networks.bus.mac=fifo", "networks.bus.queue=2", "networks.bus.bit_rate=20000"] + RAW,
                "priority-per-role": ["dds.layout=per-role"]}
        for mac, extra in macs.items():
            with self.subTest(mac=mac):
                sets = base + extra
                s = self.assert_dds_equals_sim(mac, sets, three, "bus")
                if mac == "csma":
                    self.assertGreater(s["media"][0]["collisions"], 0)
                if mac == "fifo-raw":
                    self.assertGreater(s["media"][0]["drops_by_cause"].get("queue_full", 0), 0)

    def test_lockstep_over_dds_equals_ncs_sim_for_wireless(self):
        """mac: wireless (scenarios/wireless_qbot.yaml: two loops, the robot's radio bound to its
        state, evaluated by ncs-medium from the y each uplink offer carries): lockstep over DDS
        records exactly what ncs-sim computes, frame file byte for byte, with the 802.15.4 defaults,
        in a noisy band where retries and drops by cause occur, with the 802.11b profile, and with a
        path loss of the user's (networks.air.path_loss_expr)."""
        qbot = t.scenario("wireless_qbot.yaml")
        variants = {"802.15.4": ["clock.duration=1"],
                    "lossy": ["clock.duration=1", "networks.air.noise_floor=-63"],
                    "802.11b": ["clock.duration=1", "networks.air.profile=802.11b", "networks.air.tx_power=-20",
                                "networks.air.noise_floor=-70", "networks.air.sensitivity=-90"],
                    # the user's path loss: the model and a wall 1.5 m from each receiver
                    "path_loss_expr": ["clock.duration=1", "networks.air.noise_floor=-63",
                                       'networks.air.path_loss_expr="40 + 30 * log10(max(d, 1)) + (d > 1.5 ? 6 : 0)"']}
        for name, sets in variants.items():
            with self.subTest(variant=name):
                m = self.assert_dds_equals_sim(f"wireless-{name}", sets, qbot, "air")["media"][0]
                if name in ("lossy", "path_loss_expr"):  # the comparison covers the frame-error draws and the retries
                    self.assertGreater(m["collisions"], 50)
                    self.assertGreater(m["drops_by_cause"].get("retries", 0), 0)

    def test_two_media_two_processes_equal_ncs_sim(self):
        """Uplinks on the priority bus, downlinks on a second, csma medium: two ncs-medium processes,
        each loop waiting for both; the run equals ncs-sim, both frame files included."""
        sets = ["clock.duration=1", "networks.bus.bit_rate=50000", "networks.down.mac=csma",
                "networks.down.bit_rate=20000", "networks.down.propagation=0.00005",
                "loops.*.downlink.network.medium=down"]
        scen = bus_with(3, self.scratch.sub("scenarios-two"))
        ref, sref = self.sim("sim-two", sets, scen)
        d, s = self.dds("dds-two", sets, scen)
        c = t.compare_runs(d, ref)
        self.assertFalse(c.problems, str(c))
        self.assertEqual(c.max_diff, 0.0, str(c))
        self.assertEqual([m["name"] for m in s["media"]], ["bus", "down"])
        for m in ("bus", "down"):
            with open(os.path.join(d, "media", m + ".csv")) as a, open(os.path.join(ref, "media", m + ".csv")) as b:
                self.assertEqual(a.read(), b.read(), m)
        self.assertEqual({f["channel"].split(".")[1] for f in frames(d, "down")}, {"downlink"})
        self.assertGreater(s["media"][1]["collisions"], 0)
        for loop in s["loops"]:
            self.assertIn("medium:bus", loop["processes"])
            self.assertIn("medium:down", loop["processes"])

    def test_secured_run_with_a_medium_equals_ncs_sim(self):
        """DDS Security: `tools/ncs keys` gives the medium its own identity (medium.bus) granted only the
        offer and report topics (and heartbeats) of its loops; the secured lockstep run equals ncs-sim."""
        scen = bus_with(3, self.scratch.sub("scenarios-sec"))
        ks = self.scratch.sub("keystore")
        k = subprocess.run([t.PYTHON, t.LAUNCHER, "keys", scen, "--keystore", ks], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True, env=t.env(), timeout=300)
        self.assertEqual(k.returncode, 0, k.stderr)
        self.assertIn("medium.bus", k.stdout)
        with open(os.path.join(ks, "enclaves", "medium.bus", "permissions.xml")) as f:
            perms = f.read()
        topics = set(re.findall(r"<topic>([^<]*)</topic>", perms))
        self.assertEqual(topics, {f"ncs/qbot{i}/{s}" for i in range(3) for s in
                                  ("uplink_offer", "uplink_medium", "downlink_offer", "downlink_medium", "heartbeat")})
        sets = ["clock.duration=1", "networks.bus.bit_rate=50000"]
        ref, _ = self.sim("sim-sec", sets, scen)
        d, _ = self.dds("dds-sec", sets + ["dds.security.enabled=true", f"dds.security.keystore={ks}"], scen)
        c = t.compare_runs(d, ref)
        self.assertFalse(c.problems, str(c))
        self.assertEqual(c.max_diff, 0.0, str(c))
        with open(os.path.join(d, "media", "bus.csv")) as a, open(os.path.join(ref, "media", "bus.csv")) as b:
            self.assertEqual(a.read(), b.read())

    def test_realtime_medium_releases_frames_on_the_wall_clock(self):
        """Real time: two raw-double loops on a 25 kbit/s fifo bus (nominally 2.3 times its capacity at 100 Hz):
        the medium transmits one frame at a time, each for exactly its frame time, the queue fills
        and drops, and every delivered uplink frame reaches the controller no earlier than it left the
        medium."""
        sets = ["clock.mode=realtime", "clock.duration=3", "networks.bus.mac=fifo",
                "networks.bus.bit_rate=25000", "networks.bus.queue=4"] + RAW
        d, s = self.dds("realtime", sets, bus_with(2, self.scratch.sub("scenarios-rt")))
        (m,) = s["media"]
        print(f"\n  real time: utilization {m['utilization']:.3f}, carried {m['carried']:.3f}, drops {m['drops']}, "
              f"queue delay p50 {m['queue_delay_p50'] * 1e3:.2f} ms p99 {m['queue_delay_p99'] * 1e3:.2f} ms", file=sys.stderr)
        fr = frames(d)
        sent = [f for f in fr if f["fate"] == "delivered"]
        self.assertGreater(len(sent), 200)
        self.assertGreater(m["utilization"], 1.0)
        self.assertGreater(m["drops_by_cause"].get("queue_full", 0), 0)
        # medium time is the loops' time: the first frame is offered at about t = 0
        first = min(float(f["offer"]) for f in fr)
        self.assertGreaterEqual(first, 0.0)
        self.assertLess(first, 0.05)
        prev = -1.0
        for f in sorted(sent, key=lambda f: float(f["start"])):
            start, finish = float(f["start"]), float(f["finish"])
            self.assertAlmostEqual(finish - start, int(f["frame_bits"]) / 25000.0, places=9)
            self.assertGreaterEqual(start, prev - 1e-12, "two frames on the medium at once")
            self.assertGreaterEqual(start, float(f["offer"]))
            prev = finish
        # one frame at a time: the time carried fits between the first start and the last finish
        span = max(float(f["finish"]) for f in sent) - min(float(f["start"]) for f in sent)
        self.assertLessEqual(m["carried"] * m["run_time"], span + 1e-9)
        # What the controllers received came over the medium: fresh uplink deliveries are at most
        # the delivered uplink frames of that loop, and the bus carried most of them.
        for loop in s["loops"]:
            n_up = sum(1 for f in sent if f["channel"] == f"{loop['name']}.uplink")
            fresh = sum(1 for r in rows(d, loop["name"], "measurement_q") if int(r["flags"]) & 1)
            self.assertGreater(n_up, 50, loop["name"])
            self.assertLessEqual(fresh, n_up, loop["name"])

    def test_live_view_shows_each_loops_frames_on_the_medium(self):
        """`ncs view` of a run on a shared medium: every loop gets the queueing delay of its uplink and
        downlink frames and the count of its dropped frames, read from the medium's frame file."""
        from test_live import get_json, start_view, stop_view
        sets = ["clock.duration=1", "networks.bus.mac=fifo", "networks.bus.queue=2", "networks.bus.bit_rate=20000"] + RAW
        d, s = self.dds("view", sets, bus_with(2, self.scratch.sub("scenarios-view")))
        fr = frames(d)
        p, url = start_view(d)
        try:
            data = get_json(url)
        finally:
            stop_view(p)
        self.assertEqual(data["problems"], {})
        for loop in data["loops"]:
            name = loop["name"]
            delay, drops = loop["series"]["medium_delay"], loop["series"]["medium_drops"]
            self.assertEqual(delay["labels"], ["uplink queue delay [ms] (bus)", "downlink queue delay [ms] (bus)"])
            mine = [f for f in fr if f["channel"].startswith(name + ".")]
            worst = max((float(f["start"]) - float(f["offer"])) * 1e3 for f in mine if f["fate"] == "delivered")
            shown = [v for pt in delay["points"] for v in pt[1:] if v is not None]
            self.assertTrue(shown, name)
            self.assertAlmostEqual(max(shown), worst, places=6, msg=name)  # block maxima keep the peak
            dropped = sum(1 for f in mine if f["fate"] not in ("delivered", "waiting"))
            self.assertEqual(dropped > 0, bool(drops["points"]), name)
            if dropped:
                self.assertEqual(drops["points"][-1][1], dropped, name)

    def test_killing_the_medium_fails_the_run_and_leaves_nothing(self):
        """The medium is a unit like any other: killed mid-run, the run fails naming it, every process
        stops, and the frames it decided before are on file."""
        d = self.scratch.sub("kill")
        p = t.start_launcher(bus_with(2, self.scratch.sub("scenarios-kill")), d, ["clock.duration=30"])
        try:
            pid = t.wait_for_processes(d, ["ncs-medium"])["ncs-medium"]
            # the loops run once the medium's streamed frame file grows
            deadline, path = time.time() + 60, os.path.join(d, "media", "bus.csv")
            while time.time() < deadline and (not os.path.exists(path) or os.path.getsize(path) < 20000):
                time.sleep(0.02)
            self.assertLess(time.time(), deadline, "the medium never transmitted")
            os.kill(pid, 9)
        finally:
            r = t.finish_launcher(p, 120)
        self.assertNotEqual(r.returncode, 0, r.describe())
        self.assertIn("medium/bus", r.stderr)
        self.assertEqual(t.run_processes(d), [])
        # its frame file is streamed: the frames up to the kill are there, as whole rows
        fr = frames(d)
        self.assertGreater(len(fr), 50)
        self.assertTrue(all(len(f) == 9 and None not in f.values() for f in fr))


if __name__ == "__main__":
    unittest.main()
