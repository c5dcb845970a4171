#!/usr/bin/python3
"""Secured runs over UDP start every time (docs/SECURITY.md, "Start-up").

Fast DDS 2.9.1 leaves about one secured UDP start in four with a pair of participants of which one
completed the authentication handshake and the other never does; the units then rejoin the domain
with a new participant (common/dds_process.cpp, rejoin_at).

- one host: NCS_SECURE_STARTS (default 10) consecutive starts of Section V in real time,
  `dds.transport: udp`, security on, each run to its end; every start must succeed. Prints the
  count and how many runs needed a rejoin (`tools/ncs test` runs it in a private network
  namespace with multicast on lo; the benchmark of 50 starts is `NCS_SECURE_STARTS=50`).
- two hosts (network namespaces joined by a veth pair, UDP only): NCS_SECURE_STARTS_2HOSTS
  (default 3) lockstep runs with the chain's middle on host B, secured; each ends like ncs-sim.
"""
import glob
import os
import subprocess
import sys
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

SECURE = ["dds.transport=udp", "dds.security.enabled=true"]


def keys(scenario_path, keystore):
    cmd = [t.PYTHON, t.LAUNCHER, "keys", scenario_path, "--keystore", keystore]
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=t.env(), timeout=300)
    if p.returncode != 0:
        raise AssertionError(f"$ {' '.join(cmd)}\n{p.stderr}")


def rejoined(out):
    for f in glob.glob(os.path.join(out, "logs", "*.log")):
        with open(f, errors="replace") as fh:
            if "joining the domain again" in fh.read():
                return True
    return False


class SecureStart(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        if os.environ.get("NCS_IN_NETNS") != "1" or os.geteuid() != 0:
            raise AssertionError("udp runs only inside a private network namespace: run the suite as root with "
                                 f"tools/ncs test (NCS_IN_NETNS={os.environ.get('NCS_IN_NETNS', 'unset')})")
        cls.host = t.HostLock(exclusive=True).acquire()
        cls.scratch = t.Scratch("secure-start")
        cls.keystore = cls.scratch.sub("keys")
        keys(t.scenario("section5_realtime.yaml"), cls.keystore)

    @classmethod
    def tearDownClass(cls):
        cls.scratch.cleanup()
        cls.host.release()

    def test_secured_udp_starts_every_time(self):
        n = int(os.environ.get("NCS_SECURE_STARTS", "10"))
        sets = SECURE + [f"dds.security.keystore={self.keystore}", "clock.duration=0.5"]
        failures, rejoins, restarts, t0 = [], 0, 0, time.time()
        for i in range(n):
            r = t.run_launcher(t.scenario("section5_realtime.yaml"), self.scratch.sub(f"run-{i}"), sets)
            if r.returncode != 0:
                failures.append(f"start {i + 1}: {r.describe()}")
            rejoins += rejoined(r.out)
            restarts += os.path.isdir(os.path.join(r.out, "start-attempt-1"))
        print(f"\n  secured UDP starts: {n - len(failures)} of {n} consecutive runs started and ended "
              f"({rejoins} needed a rejoin, {restarts} a restart by the launcher), {time.time() - t0:.0f} s", file=sys.stderr)
        self.assertFalse(failures, "\n\n".join(failures[:3]))

    def test_unmatched_start_is_made_again(self):
        # A plant whose first start never matches (NCS_TEST_BREAK_PLANT_UNMATCHED_ONCE, an
        # NCS_TEST_HOOKS build) fails that start at clock.startup_timeout; the launcher starts
        # the secured run again from nothing and it runs. Negative controls: without the restart
        # (NCS_TEST_BREAK_NO_RESTART) the same start fails the run, and an unsecured run is never
        # restarted (its start failures are not the middleware's handshake).
        sets = SECURE + [f"dds.security.keystore={self.keystore}", "clock.duration=0.5", "clock.startup_timeout=8"]
        cases = (("restarted", sets, {}), ("no-restart", sets, {"NCS_TEST_BREAK_NO_RESTART": "1"}),
                 ("unsecured", ["dds.transport=udp", "dds.security.enabled=false", "clock.duration=0.5", "clock.startup_timeout=3"], {}))
        results = {}
        for name, case_sets, extra_env in cases:
            out = self.scratch.sub(f"unmatched-{name}")
            env = dict(t.env(), NCS_TEST_BREAK_PLANT_UNMATCHED_ONCE=out + ".marker", **extra_env)
            p = t.start_launcher(t.scenario("section5_realtime.yaml"), out, case_sets, env=env)
            results[name] = t.finish_launcher(p, timeout=120)
            self.assertTrue(os.path.exists(out + ".marker"), f"{name}: the hook never fired (not an NCS_TEST_HOOKS build?)")
        r = results["restarted"]
        self.assertEqual(r.returncode, 0, r.describe())
        self.assertEqual(r.summary().get("start_attempts"), 2, r.summary())
        self.assertIn("starting the run again, attempt 2 of 3", r.stderr)
        with open(os.path.join(r.out, "start-attempt-1", "logs", "plant_qbot.log")) as f:
            self.assertIn("peers did not match within clock.startup_timeout", f.read())
        with open(os.path.join(r.out, "logs", "plant_qbot.log")) as f:
            self.assertIn("ready: every endpoint matched", f.read())
        # The same folder run in again (a start that needs no restart): the earlier run's failed
        # start is not left there to pass for this one's.
        again = t.finish_launcher(t.start_launcher(t.scenario("section5.yaml"), r.out, ["clock.duration=0.2"]),
                                  timeout=120)
        self.assertEqual(again.returncode, 0, again.describe())
        self.assertFalse(os.path.exists(os.path.join(r.out, "start-attempt-1")), "a stale start-attempt-1/ was kept")
        for name in ("no-restart", "unsecured"):
            r = results[name]
            self.assertNotEqual(r.returncode, 0, f"{name}: the never-matching start did not fail the run\n" + r.describe())
            self.assertIn("peers did not match within clock.startup_timeout", r.stderr, r.describe())
            self.assertNotIn("starting the run again", r.stderr, r.describe())
            self.assertFalse(os.path.exists(os.path.join(r.out, "start-attempt-1")), name)

    def test_secured_two_hosts_over_veth(self):
        n = int(os.environ.get("NCS_SECURE_STARTS_2HOSTS", "3"))
        scen = t.scenario("section5.yaml")
        ks = self.scratch.sub("keys-lockstep")
        keys(scen, ks)
        sets = ["clock.duration=2", "dds.transport=udp", "dds.shared_memory=false", "dds.data_sharing=false",
                "dds.security.enabled=true", f"dds.security.keystore={ks}"]
        resolved = self.scratch.sub("two-hosts.yaml")
        subprocess.run([os.path.join(t.BIN, "ncs-check"), scen, "--resolved", resolved] +
                       [x for s in sets for x in ("--set", s)], check=True, stdout=subprocess.DEVNULL)
        ref = self.scratch.sub("two-hosts-sim")
        s = t.run_sim(scen, ref, ["clock.duration=2"])
        self.assertEqual(s.returncode, 0, s.describe())
        middle = (("ncs-sensor", []), ("ncs-channel", ["--role", "uplink"]), ("ncs-controller", []),
                  ("ncs-channel", ["--role", "downlink"]), ("ncs-actuator", []))
        ok = 0
        with t.TwoHosts(8, "ncsS") as hosts:
            for i in range(n):
                out = self.scratch.sub(f"two-hosts-{i}")
                # Plant and recorder on host A, sensor .. actuator on host B.
                problem = t.run_split(resolved, out, hosts.nsb, domain=20 + i, on_b=middle, units_out=True)
                if problem is not None:
                    self.fail(f"two hosts, secured start {i + 1} of {n}: {problem}")
                ok += 1
                self.assertEqual(t.compare_runs(out, ref).max_diff, 0.0, f"start {i + 1}: differs from ncs-sim")
        print(f"\n  secured starts across a veth pair: {ok} of {n}", file=sys.stderr)


if __name__ == "__main__":
    unittest.main(verbosity=2)
