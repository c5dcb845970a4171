#!/usr/bin/python3
"""The benchmark driver end to end: `tools/bench/run_bench.py --smoke` into a temporary folder,
then the JSON must hold every section with sane numbers (positive, finite latencies, integer
counts, throughput > 0, peak RSS > 0) and the run must leave no process and no shared-memory file
behind (seen in /proc and /dev/shm by the test itself, not by the driver's JSON). The order p50 <= p99 <= max of one sample is the percentile function's, checked on known
data (test_percentiles), not on the run's figures where it cannot fail.
No timing thresholds: the figures depend on the machine."""
import importlib.util
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest

ROOT = os.environ.get("NCS_ROOT") or os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BUILD = os.environ.get("NCS_BUILD_DIR", os.path.join(ROOT, "build"))
DRIVER = os.path.join(ROOT, "tools", "bench", "run_bench.py")


sys.path.insert(0, os.path.join(ROOT, "tools"))
from ncslib.shm import shm_files_of, used_shm_files  # noqa: E402  (/proc/PID/maps and fd readers)


def tagged_processes(tag):
    """Live (not zombie) pids whose environment holds tag."""
    pids, raw = [], tag.encode()
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) == os.getpid():
            continue
        try:
            with open(f"/proc/{d}/environ", "rb") as f:
                if raw not in f.read().split(b"\0"):
                    continue
            with open(f"/proc/{d}/stat") as f:
                if f.read().rsplit(")", 1)[1].split()[0] == "Z":
                    continue
        except OSError:
            continue
        pids.append(int(d))
    return pids


def process_name(pid):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().replace(b"\0", b" ").decode(errors="replace").strip()[:200]
    except OSError:
        return "(gone)"


class BenchSmoke(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        for exe in ("ncs-bench-pingpong", "ncs-bench-compute", "ncs-plant", "ncs-record", "ncs-sim", "ncs-check"):
            if not os.access(os.path.join(BUILD, "bin", exe), os.X_OK):
                raise AssertionError(f"{exe} is not built in {BUILD}: build first (tools/ncs build)")
        cls.tmp = tempfile.mkdtemp(prefix="ncs-bench-smoke-")
        out = os.path.join(cls.tmp, "results")
        # Every process the driver starts inherits this tag: /proc/PID/environ finds them, whoever
        # their parent is by then. The test runs alone (RUN_SERIAL).
        cls.tag = f"NCS_BENCH_SMOKE_TAG={os.getpid()}-{cls.tmp}"
        env = dict(os.environ, NCS_BUILD_DIR=BUILD, NCS_ROOT=ROOT)
        env["NCS_BENCH_SMOKE_TAG"] = cls.tag.split("=", 1)[1]
        cls.shm_before = set(os.listdir("/dev/shm"))
        cls.seen_pids, cls.seen_shm = set(), set()
        log_path = os.path.join(cls.tmp, "driver.log")
        with open(log_path, "w") as logf:
            p = subprocess.Popen(["/usr/bin/python3", DRIVER, "--smoke", "--out", out, "--build", BUILD],
                                 stdout=logf, stderr=subprocess.STDOUT, text=True, env=env, start_new_session=True)
            deadline = time.time() + 540
            while p.poll() is None and time.time() < deadline:
                tagged = tagged_processes(cls.tag)
                cls.seen_pids |= set(tagged)
                cls.seen_shm |= shm_files_of(tagged)
                time.sleep(0.25)
            timed_out = p.poll() is None
            if timed_out:
                os.killpg(p.pid, signal.SIGKILL)
            p.wait()
        cls.proc = p
        with open(log_path) as f:
            cls.log = f.read()
        if timed_out:
            cls.log += "\n(test: the driver did not finish within 540 s; killed its process group)\n"
        # What the driver left (alive 5 s after it ended) is reported by test_nothing_left_behind;
        # it is killed here all the same, so that it cannot load the tests that run after this one.
        deadline = time.time() + 5
        while tagged_processes(cls.tag) and time.time() < deadline:
            time.sleep(0.1)
        cls.left = {pid: process_name(pid) for pid in sorted(tagged_processes(cls.tag))}
        for pid in cls.left:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        path = os.path.join(out, "bench.json")
        cls.R = json.load(open(path)) if os.path.exists(path) else None
        cls.md = open(os.path.join(out, "bench.md")).read() if os.path.exists(os.path.join(out, "bench.md")) else ""

    @classmethod
    def tearDownClass(cls):
        if os.environ.get("NCS_BENCH_KEEP"):
            print(f"kept {cls.tmp}", file=sys.stderr)
            return
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def setUp(self):
        self.assertIsNotNone(self.R, "no bench.json written:\n" + self.log[-4000:])

    # -------------------------------------------------------------- helpers
    def check_stats(self, s, what, positive=True):
        self.assertIsInstance(s, dict, what)
        self.assertGreater(s["count"], 0, f"{what}: no samples")
        self.assertIsInstance(s["count"], int, f"{what}: count")
        for k in ("p50", "p99", "max"):
            self.assertIsNotNone(s[k], f"{what}: {k} missing")
            self.assertTrue(math.isfinite(s[k]), f"{what}: {k} = {s[k]}")
        if positive:
            self.assertGreater(s["p50"], 0, f"{what}: p50 <= 0")

    def check_resources(self, r, what):
        self.assertGreater(r["processes"], 0, f"{what}: no process sampled")
        self.assertGreater(r["max_peak_rss_mb"], 0, f"{what}: peak RSS not positive")
        for role, v in r["by_role"].items():
            self.assertGreater(v["peak_rss_mb"], 0, f"{what}/{role}")
            # A mean of /proc CPU shares: at most every core of the machine (with rounding slack).
            self.assertLessEqual(v["cpu_pct_mean"], 100.0 * (os.cpu_count() or 1) + 1.0, f"{what}/{role}")

    # -------------------------------------------------------------- tests
    def test_percentiles(self):
        """The driver's percentiles (linear interpolation between closest ranks, as common/records.cpp)
        on known data: what makes p50 <= p99 <= max of every figure hold."""
        spec = importlib.util.spec_from_file_location("run_bench", DRIVER)
        rb = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(rb)
        s = rb.stats([float(v) for v in range(101, 0, -1)])  # 1..101, unsorted
        self.assertEqual((s["count"], s["min"], s["max"]), (101, 1.0, 101.0))
        self.assertAlmostEqual(s["p50"], 51.0)
        self.assertAlmostEqual(s["p90"], 91.0)
        self.assertAlmostEqual(s["p99"], 100.0)
        self.assertAlmostEqual(s["p999"], 100.9)
        self.assertAlmostEqual(s["mean"], 51.0)
        self.assertAlmostEqual(rb.percentile([0.0, 10.0], 25), 2.5)
        self.assertEqual(rb.stats([])["count"], 0)

    def test_driver_succeeded(self):
        self.assertEqual(self.proc.returncode, 0, "run_bench.py --smoke failed:\n" + self.log[-4000:])
        self.assertEqual(self.R["errors"], [], "\n".join(self.R["errors"]) + "\n" + self.log[-3000:])
        self.assertEqual(self.R["mode"], "smoke")

    def test_machine_info(self):
        m = self.R["machine"]
        self.assertTrue(m["cpu_model"])
        self.assertGreater(m["cores"], 0)
        self.assertTrue(m["versions"]["libfastrtps2.9"], "Fast DDS version missing")
        self.assertTrue(m["versions"]["g++"])
        self.assertIn("transport", m)

    def test_raw_floor(self):
        raw = self.R["results"]["raw"]
        for k in ("pingpong_shm", "pingpong_udp", "pingpong_shm_no_datasharing", "pingpong_shm_realtime_qos"):
            self.assertIsNotNone(raw.get(k), k)
            self.check_stats(raw[k]["one_hop_us"], k + " one hop")
            self.check_stats(raw[k]["rtt_us"], k + " rtt")
            self.assertGreater(raw[k]["round_trips_per_s"], 0)
            self.assertAlmostEqual(raw[k]["one_hop_us"]["p50"] * 2, raw[k]["rtt_us"]["p50"], delta=1e-3 * raw[k]["rtt_us"]["p50"])
        self.assertIs(raw["pingpong_shm"]["transport"]["shared_memory"], True)
        self.assertFalse(raw["pingpong_udp"]["transport"]["shared_memory"])
        self.assertFalse(raw["pingpong_udp"]["transport"]["data_sharing"])
        for k in ("ring6_shm", "ring6_udp"):
            self.assertEqual(raw[k]["processes"], 6, k)
            self.assertGreater(raw[k]["steps_per_s"], 0, k)
            self.check_stats(raw[k]["per_hop_us"], k)
            self.check_stats(raw[k]["step_us"], k)
        for k in ("chain4_1000hz", "chain4_100hz"):
            c = raw[k]
            self.assertEqual(c["hops"], 4)
            self.assertEqual(c["processes"], 5)
            self.check_stats(c["latency_us"], k)
            self.check_stats(c["per_hop_us"], k)
            self.assertGreater(c["received"], 0)
            self.assertIsInstance(c["deadline_misses"], int, k)  # an unsigned count: only its type can be wrong
            for r in c["resources"]:
                self.assertGreater(r["vm_hwm_kb"], 0)

    def test_study(self):
        st = self.R["results"]["study"]
        c = st["configs"]
        # Every configuration of the study ran, counted its samples and was lossless (a strictly
        # sequential ring stops at the first loss); the OS floor is a ring of pipes.
        for name in ("os_floor", "os_floor_spread", "datasharing_best_effort", "datasharing_reliable", "shm_best_effort",
                     "udp_best_effort", "waitset", "two_threads", "async_publish", "preallocated", "dynamic_payloads",
                     "affinity_spread", "affinity_one") + (("sched_fifo",) if os.geteuid() == 0 else ()):
            self.assertIn(name, c)
            self.assertGreater(c[name]["steps_per_s"] or 0, 0, name)
            self.assertLessEqual(c[name]["per_hop_p50_us"], c[name]["per_hop_p99_us"], name)
            if not c[name]["floor"]:
                self.assertTrue(c[name]["lossless"], f"{name}: {c[name]}")
                self.assertEqual(c[name]["sent"], c[name]["received"], name)
                self.assertGreater(c[name]["sent"], 0, name)
        self.assertEqual(c["os_floor"]["of_os_floor"], 1.0)
        self.assertIn(st["best_lossless"]["config"], c)
        self.assertGreater(st["best_lossless"]["of_os_floor"], 0)
        self.assertIn("## Raw configuration study", self.md)

    def test_lockstep(self):
        ls = self.R["results"]["lockstep"]
        self.assertGreater(ls["shm"]["steps_per_s"], 0)
        self.assertGreater(ls["shm"]["per_hop_us"], 0)
        self.assertGreater(ls["shm"]["steps"], 0)
        self.check_resources(ls["shm"]["resources"], "lockstep")
        roles = {p["role"] for p in ls["shm"]["processes"]}
        self.assertTrue({"plant", "sensor", "uplink", "controller", "downlink", "actuator", "recorder"} <= roles, roles)
        self.assertGreater(ls["ncs_sim"]["steps_per_s"], 0)
        self.check_stats(ls["compute_us"]["sample_total"], "compute per sample")
        if os.geteuid() == 0:  # SCHED_FIFO needs root
            self.assertGreater(ls["fifo"]["steps_per_s"] or 0, 0, "the SCHED_FIFO lockstep run")

    def test_realtime(self):
        rt = self.R["results"]["realtime"]
        for k in ("100hz", "1000hz"):
            self.assertIn(k, rt)
            self.check_stats(rt[k]["latency_us"], k)
            self.check_stats(rt[k]["per_hop_us"], k + " per hop")
            self.assertAlmostEqual(rt[k]["per_hop_us"]["p99"] * 4, rt[k]["latency_us"]["p99"], delta=1e-6 * rt[k]["latency_us"]["p99"])
            self.assertIsInstance(rt[k]["deadline_misses"], int, k)
            self.check_resources(rt[k]["resources"], k)
            self.assertEqual(rt[k]["expected_samples"], int(rt[k]["rate_hz"] * rt[k]["duration_s"]))
        if os.geteuid() == 0:  # SCHED_FIFO variant, emulator and raw chain alike
            self.check_stats(rt["1000hz_fifo"]["latency_us"], "1000hz_fifo")
            b = rt["1000hz_fifo"]["baseline_chain4"]["latency_us"]  # mean of the chains before and after
            self.assertGreater(b["p50"], 0)
            self.assertLessEqual(b["p50"], b["p99"])
            self.assertIn("realtime_1khz_p99_fifo", self.R["results"]["targets"])

    def test_scaling(self):
        sc = self.R["results"]["scaling"]
        for n, layout in ((1, "per-loop"), (4, "per-loop"), (16, "per-role"), (64, "per-role")):
            key = f"{n}_{layout}"
            ls = sc["lockstep"].get(key)
            self.assertIsNotNone(ls, f"lockstep {key} missing")
            self.assertEqual(ls["steps_per_s_per_loop"]["count"], n, f"lockstep {key}: not every loop measured")
            self.assertGreater(ls["steps_per_s_per_loop"]["min"], 0)
            self.assertGreater(ls["steps_per_s_total"], 0)
            # Six roles per loop (or per role) + the recorder; the /proc sampler (every 0.25 s) sees
            # every role, and at most that many processes.
            expected = 6 * n + 1 if layout == "per-loop" else 7
            roles = {p["role"] for p in ls["processes"]}
            self.assertTrue({"plant", "sensor", "uplink", "controller", "downlink", "actuator", "recorder"} <= roles,
                            f"{key}: roles sampled {roles}")
            self.assertLessEqual(ls["resources"]["processes"], expected, f"{key}: processes sampled")
            if layout == "per-role":
                self.assertEqual(ls["resources"]["processes"], 7, f"{key}: one process per role")
            if n == 64:
                continue  # --smoke runs 64 loops in lockstep only (a 64-loop start-up alone takes seconds)
            rt = sc["realtime"].get(key)
            self.assertIsNotNone(rt, f"realtime {key} missing")
            self.check_stats(rt["latency_us"], f"realtime {key}")
            self.assertEqual(rt["per_loop_p99_us"]["count"], n, f"realtime {key}: not every loop measured")

    def test_order(self):
        od = self.R["results"]["order"]
        for n in (2, 4, 8):
            r = od[f"n{n}"]
            self.assertEqual(r["n"], n)
            self.check_stats(r["controller_step_us"], f"n={n} step")
            self.assertGreater(r["steps_per_s"], 0)
            self.check_stats(r["compute_us"]["controller_as_node"], f"n={n} law")

    def test_targets_and_report(self):
        t = self.R["results"]["targets"]
        for k in ("lockstep_per_hop", "realtime_1khz_per_hop", "lockstep_throughput", "realtime_1khz_p99",
                  "raw_best_of_os_floor", "lockstep_vs_best_raw",
                  "scaling_p99_16_over_1", "scaling_64_loops", "rss_per_process"):
            self.assertIn(k, t)
            self.assertIn("met", t[k])
        self.assertGreater(t["lockstep_throughput"]["ratio"], 0)
        self.assertGreater(t["lockstep_per_hop"]["ratio"], 0)
        self.assertGreater(t["realtime_1khz_p99"]["ratio"], 0)
        self.assertTrue(t["scaling_64_loops"]["lockstep_ran"])
        self.assertLess(t["rss_per_process"]["max_peak_rss_mb"], 4096)
        for heading in ("## Raw floor", "## Lockstep throughput", "## Real time", "## Scaling", "## Targets"):
            self.assertIn(heading, self.md)

    def test_nothing_left_behind(self):
        """Checked here in /proc and /dev/shm, not taken from the driver's own JSON: no process
        the driver started (found by the tag in its environment) is alive, no /dev/shm file is new;
        and processes and files of the run were seen while it ran (else the check is empty)."""
        self.assertGreater(len(self.seen_pids), 5, "hardly any process of the driver was seen (tracking broken?)")
        self.assertTrue(self.seen_shm, "no /dev/shm file of the driver's processes was seen (tracking broken?)")
        self.assertEqual(self.left, {}, "processes the driver started were still alive 5 s after it ended (killed since)")
        # The driver's processes are gone by now: a new file that no live process holds is theirs,
        # left behind; one that another program on the machine holds (a suite beside this one,
        # a port file of a shared domain) is that program's.
        held = used_shm_files()
        new = sorted(f for f in set(os.listdir("/dev/shm")) - self.shm_before if f not in held)
        self.assertEqual(new, [], f"/dev/shm files left behind ({len(self.seen_shm)} seen during the run)")


if __name__ == "__main__":
    unittest.main(verbosity=2)
