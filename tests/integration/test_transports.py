#!/usr/bin/python3
"""Transports other than the default loopback one: udp (multicast discovery), discovery-server,
and two hosts made of network namespaces joined by a veth pair (UDP only, no shared memory).

udp and discovery-server participants may only run inside a private network namespace, so
these tests need `tools/ncs test` as root to put the suite in one (NCS_IN_NETNS=1); anywhere else
the class fails with the reason instead of skipping."""
import csv
import os
import subprocess
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ncs_testlib import TwoHosts, run_split  # noqa: E402

ROOT = os.environ.get("NCS_ROOT", os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
BUILD = os.environ.get("NCS_BUILD_DIR", os.path.join(ROOT, "build"))
BIN = os.path.join(BUILD, "bin")
NCS = os.path.join(ROOT, "tools", "ncs")
SCENARIO = os.path.join(ROOT, "scenarios", "section5.yaml")
IN_NETNS = os.environ.get("NCS_IN_NETNS") == "1" and os.geteuid() == 0
SIGNALS = ["state", "measurement_q", "command", "command_q", "input", "telemetry"]
SKIP_COLS = {"sensor_ns", "send_ns", "recv_ns", "step_ns"}


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def max_difference(a_dir, b_dir, loop="qbot"):
    worst = 0.0
    for sig in SIGNALS:
        a, b = rows(os.path.join(a_dir, loop, sig + ".csv")), rows(os.path.join(b_dir, loop, sig + ".csv"))
        if len(a) != len(b):
            raise AssertionError(f"{sig}: {len(a)} rows against {len(b)}")
        for ra, rb in zip(a, b):
            for c in ra:
                if c not in SKIP_COLS:
                    worst = max(worst, abs(float(ra[c]) - float(rb[c])))
    return worst


def reference(tmp, sets):
    out = os.path.join(tmp, "sim")
    subprocess.run([os.path.join(BIN, "ncs-sim"), SCENARIO, "--out", out, "--quiet"] +
                   [x for s in sets for x in ("--set", s)], check=True)
    return out


def live_discovery_servers():
    """PIDs of running (not zombie) fast-discovery-server processes."""
    out = set()
    for pid in os.listdir("/proc"):
        try:
            with open(f"/proc/{pid}/stat") as f:
                st = f.read()
        except OSError:
            continue
        if "(fast-discovery" in st and st[st.rindex(")") + 2] != "Z":
            out.add(int(pid))
    return out


class Transports(unittest.TestCase):
    # Unsecured on purpose (these tests are about the transports; a run reachable from the network
    # refuses to start unprotected unless told so explicitly; secured runs: test_security.py).
    SETS = ["clock.duration=2", "dds.security.enabled=false"]

    @classmethod
    def setUpClass(cls):
        # Not a skip: a suite run outside a namespace (not root) must say so by failing, not pass silently.
        if not IN_NETNS:
            raise AssertionError("udp/discovery-server run only inside a private network namespace: run the suite "
                                 "as root with tools/ncs test (NCS_IN_NETNS=1, euid 0); here NCS_IN_NETNS="
                                 f"{os.environ.get('NCS_IN_NETNS', 'unset')}, euid {os.geteuid()}")

    def run_launcher(self, out, sets):
        env = dict(os.environ, NCS_BUILD_DIR=BUILD)
        p = subprocess.run([NCS, "run", SCENARIO, "--out", out, "--no-plot", "--quiet"] +
                           [x for s in sets for x in ("--set", s)], env=env, capture_output=True, text=True, timeout=300)
        self.assertEqual(p.returncode, 0, p.stderr)

    def check_transport(self, transport):
        with tempfile.TemporaryDirectory() as tmp:
            sets = self.SETS + [f"dds.transport={transport}"]
            out = os.path.join(tmp, "emu")
            self.run_launcher(out, sets)
            self.assertLess(max_difference(out, reference(tmp, self.SETS)), 1e-9)

    def test_udp_multicast_discovery(self):
        self.check_transport("udp")

    def test_discovery_server(self):
        before = live_discovery_servers()
        self.check_transport("discovery-server")
        self.assertEqual(live_discovery_servers() - before, set(), "the run's discovery server outlived the run")

    def test_two_hosts_over_veth(self):
        """Plant and recorder on host A, sensor, channels, controller and actuator on host B: the
        units writing the files into the one folder both hosts see (recording.collect: local,
        the lockstep default), and the recorder observing the samples across the veth with only
        the recorder given the folder (collect: observer, hosts that share no folder)."""
        for collect in ("local", "observer"):
            with self.subTest(collect=collect):
                self.two_hosts(collect)

    def test_shared_medium_on_another_host(self):
        """Both channels on a shared bus whose process (ncs-medium) runs on host A with the plant,
        the channels on host B: every frame crosses the veth twice (offer, report), and the run
        still equals ncs-sim, frame file included."""
        self.two_hosts("local", medium=True)

    def two_hosts(self, collect, medium=False):
        with tempfile.TemporaryDirectory() as tmp:
            # 4 s = 400 lockstep steps: more than the 256-sample history, which once filled
            # without data-sharing before the first acknowledgment ("DDS write failed").
            sets = ["clock.duration=4", "dds.transport=udp", "dds.security.enabled=false", "dds.shared_memory=false", "dds.data_sharing=false",
                    f"recording.collect={collect}"]
            on_bus = ["networks.bus.mac=priority", "networks.bus.bit_rate=20000",
                      "loops.*.uplink.network.medium=bus", "loops.*.downlink.network.medium=bus"] if medium else []
            sets += on_bus
            resolved = os.path.join(tmp, "resolved.yaml")
            subprocess.run([os.path.join(BIN, "ncs-check"), SCENARIO, "--resolved", resolved] +
                           [x for s in sets for x in ("--set", s)], check=True, stdout=subprocess.DEVNULL)
            middle = (("ncs-sensor", []), ("ncs-channel", ["--role", "uplink"]), ("ncs-controller", []),
                      ("ncs-channel", ["--role", "downlink"]), ("ncs-actuator", []))
            out = os.path.join(tmp, "emu")
            with TwoHosts(7, "ncsT") as hosts:
                problem = run_split(resolved, out, hosts.nsb, domain=7, on_b=middle,
                                    on_a=[("ncs-medium", ["--medium", "bus"])] if medium else [],
                                    units_out=collect == "local")
            self.assertIsNone(problem, problem)
            ref = reference(tmp, ["clock.duration=4"] + on_bus)
            self.assertLess(max_difference(out, ref), 1e-9)
            if medium:
                with open(os.path.join(out, "media", "bus.csv")) as a, open(os.path.join(ref, "media", "bus.csv")) as b:
                    got, want = a.read(), b.read()
                self.assertGreater(want.count("\n"), 700)
                self.assertEqual(got, want, "the medium's schedule across the veth differs from ncs-sim's")


if __name__ == "__main__":
    unittest.main(verbosity=2)
