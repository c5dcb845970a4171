"""The benchmark's runs, section by section (class Bench), and the targets they are held to."""
import csv
import glob
import json
import os
import statistics
import shutil
import subprocess
import time

from .common import CHAIN_HOPS, MODES, RING_HOPS, ROOT, TARGETS, log
from .procs import ProcSampler, resource_summary
from .report import f
from .stats import percentile, ratio, stats
from .fidelity import FidelityMixin
from .study import StudyMixin


class Bench(StudyMixin, FidelityMixin):
    def __init__(self, args, out):
        self.args, self.out = args, out
        self.m = MODES[args.mode]
        self.build = os.path.abspath(args.build)
        self.bin = os.path.join(self.build, "bin")
        os.environ["NCS_BUILD_DIR"] = self.build
        self.ncs = self.load_launcher()
        self.results = {}
        self.errors = []
        self.nudges = {}
        self.domains = set()
        self.retries = []
        self.stopping = False

    def load_launcher(self):
        """The launcher's package (tools/ncslib); it reads NCS_BUILD_DIR (set above) at each use."""
        import ncslib
        return ncslib

    def exe(self, name):
        p = os.path.join(self.bin, name)
        if not os.access(p, os.X_OK):
            raise SystemExit(f"run_bench: {p} missing: build it (cmake --build {self.build} --target {name})")
        return p

    # ---- raw floor
    def pingpong(self, name, mode, extra, probe=False):
        """One ncs-bench-pingpong run. probe: a run expected to fail (recorded, not an error)."""
        path = os.path.join(self.out, "raw", name + ".json")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        if os.path.exists(path):
            os.remove(path)
        cmd = [self.exe("ncs-bench-pingpong"), "--mode", mode, "--json", path, "--quiet"] + [str(x) for x in extra]
        log(f"raw {name}: {' '.join(cmd[1:])}")
        t0 = time.time()
        for attempt in (1, 2):
            p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=900,
                               preexec_fn=self.ncs._child_setup)  # dies with this driver (PR_SET_PDEATHSIG)
            if (p.returncode == 0 and os.path.exists(path)) or probe or attempt == 2 or self.stopping:
                break
            why = (f"killed by signal {-p.returncode} from outside the benchmark" if p.returncode < 0
                   else f"exit {p.returncode}: {p.stderr.strip()[-400:]}")
            self.retries.append({"run": name, "first_attempt": why})
            log(f"raw {name}: {why}; running it once more")
        err = p.stderr.strip()[-600:]
        if p.returncode != 0 or not os.path.exists(path):
            if probe:
                return {"probe": True, "failed": True, "error": err, "seconds": time.time() - t0, "args": cmd[1:]}
            self.errors.append(f"raw {name}: exit {p.returncode}: {err}")
            log(self.errors[-1])
            return None
        with open(path) as f:
            r = json.load(f)
        self.domains.add(r.get("domain", -1))
        r["wall_seconds"] = time.time() - t0
        log(f"raw {name}: {r['wall_seconds']:.1f} s")
        if probe:
            r.update({"probe": True, "failed": False})
        return r

    def section_raw(self):
        m = self.m
        pp = ["--samples", m["pp_samples"], "--warmup", m["pp_warmup"]]
        ring = ["--hops", RING_HOPS, "--samples", m["ring_samples"], "--warmup", m["ring_warmup"]]
        udp = ["--shm", 0, "--data-sharing", 0]
        res = {}
        # Lockstep QoS (KEEP_ALL, max 256) only works with data-sharing: without it a writer that
        # publishes from the listener blocks on its full history (see the probe below).
        res["pingpong_shm"] = self.pingpong("pingpong_shm", "pingpong", pp)
        res["pingpong_shm_realtime_qos"] = self.pingpong("pingpong_shm_realtime_qos", "pingpong", pp + ["--qos", "realtime"])
        res["pingpong_shm_no_datasharing"] = self.pingpong("pingpong_shm_no_datasharing", "pingpong",
                                                           pp + ["--data-sharing", 0, "--qos", "realtime"])
        res["pingpong_udp"] = self.pingpong("pingpong_udp", "pingpong", pp + udp + ["--qos", "realtime"])
        res["ring6_shm"] = self.pingpong("ring6_shm", "ring", ring)
        res["ring6_shm_realtime_qos"] = self.pingpong("ring6_shm_realtime_qos", "ring", ring + ["--qos", "realtime"])
        res["ring6_udp"] = self.pingpong("ring6_udp", "ring", ring + udp + ["--qos", "realtime"])
        # The same ring with one more process reading every hop, as ncs-record does in the emulator.
        res["ring6_shm_observer"] = self.pingpong("ring6_shm_observer", "ring", ring + ["--observer", 1])
        # (The same with the observer taking batches every 20 ms, --observer 2, is no longer run: with
        # the best-effort ring readers the ring outruns a reliable reader that acknowledges every
        # 20 ms, its 256-sample writer history fills and the write fails: "DDS write failed".)
        for hz in (1000, 100):
            res[f"chain4_{hz}hz"] = self.pingpong(f"chain4_{hz}hz", "chain", [
                "--hops", CHAIN_HOPS, "--rate", hz, "--duration", m["chain_s"], "--warmup", max(1, int(hz * m["chain_warmup_s"]))])
        res["chain4_1000hz_observer"] = self.pingpong("chain4_1000hz_observer", "chain", [
            "--hops", CHAIN_HOPS, "--rate", 1000, "--duration", m["chain_s"], "--warmup", int(1000 * m["chain_warmup_s"]),
            "--observer", 1])
        if m["udp_emulator"]:
            res["chain4_1000hz_udp"] = self.pingpong("chain4_1000hz_udp", "chain", [
                "--hops", CHAIN_HOPS, "--rate", 1000, "--duration", m["chain_s"], "--warmup", int(1000 * m["chain_warmup_s"])] + udp)
        self.results["raw"] = res
        # The lockstep QoS with reliable readers and no data-sharing: expected to stop after 256
        # samples (a KEEP_ALL history written from the listener fills before the first acknowledgment).
        if self.args.mode != "smoke":
            self.results.setdefault("probes", {})["raw_lockstep_qos_udp_reliable"] = self.pingpong(
                "probe_lockstep_qos_udp", "pingpong", ["--samples", 400, "--warmup", 0, "--scenario",
                                                       os.path.join(ROOT, "scenarios", "section5.yaml"),
                                                       "--set", "dds.lockstep_control=reliable"] + udp, probe=True)

    # ---- emulator runs
    @staticmethod
    def plant_rate(d):
        """Steps/s the plant reports at the end of a lockstep run (logs/plant*.log)."""
        import re
        for lf in glob.glob(os.path.join(d, "logs", "plant*.log")):
            with open(lf, errors="replace") as fl:
                m = re.search(r"lockstep: (\d+) steps in ([0-9.]+) s", fl.read())
            if m and float(m.group(2)) > 0:
                return int(m.group(1)) / float(m.group(2))
        return None

    def emulate(self, name, scenario, sets, probe=False, no_summary=False):
        """One run through the launcher's run_scenario (what `tools/ncs run ... --no-plot --quiet` does
        after its build check), sampled from /proc. Returns (summary, run dir, resources) or None."""
        d = os.path.join(self.out, "runs", name)
        if os.path.exists(d):
            shutil.rmtree(d)
        # The benchmark measures timing; a real-time recorder starved of CPU (SCHED_FIFO stages,
        # 16+ loops) loses records, which is counted and reported, not a failed measurement.
        sets = list(sets) + ["recording.allow_loss=true"]
        log(f"emulator {name}: {os.path.relpath(scenario, ROOT)} " + " ".join(f"--set {s}" for s in sets))
        for attempt in (1, 2):
            t0, m0 = time.time(), time.monotonic_ns()
            with ProcSampler(0.25, nudge_after=1.0) as sampler:
                code, summary = self.ncs.run_scenario(scenario, sets, d, quiet=True, plot=False, label=f"bench {name}")
            wall, m1 = time.time() - t0, time.monotonic_ns()
            if (code == 0 and (summary or no_summary)) or probe or attempt == 2 or self.stopping:
                break
            # A failed run is run once more (and listed in bench.json under `retried`): 130 is a
            # SIGINT/SIGTERM this driver did not send (another user's cleanup on a shared
            # machine); anything else is the emulator failing, which the first attempt's logs show.
            why = "interrupted by a signal from outside the benchmark" if code == 130 else \
                f"launcher exit {code}: " + self.error_lines(d)
            self.retries.append({"run": name, "first_attempt": why})
            log(f"emulator {name}: {why}; running it once more")
            keep = d + ".failed"
            shutil.rmtree(keep, ignore_errors=True)
            shutil.move(d, keep)
        phases = self.phases(d, m0, m1)
        procs = sampler.report()
        self.domains |= sampler.domains()
        log(f"emulator {name}: launcher returned {code} after {wall:.1f} s")
        if sampler.nudged:
            log(f"emulator {name}: the recorder was still waiting {sampler.nudged['after_s']:.1f} s after every other "
                f"process had exited (plant DONE heartbeat lost): sent it SIGUSR2")
        if probe:
            samples = summary["loops"][0]["samples"] if summary else None
            why = ""
            for lf in sorted(os.listdir(os.path.join(d, "logs"))) if os.path.isdir(os.path.join(d, "logs")) else []:
                with open(os.path.join(d, "logs", lf), errors="replace") as fl:
                    for line in fl:
                        if "[error]" in line:
                            why += f"{lf}: {line.strip()}; "
            return {"probe": True, "failed": code != 0, "launcher_exit": code, "samples_recorded": samples,
                    "errors": why[:1000], "seconds": wall}
        if code != 0 or not (summary or no_summary):
            self.errors.append(f"emulator {name}: launcher exit {code} (logs in {d}/logs)")
            log(self.errors[-1])
            return None
        self.nudges[name] = sampler.nudged
        res = resource_summary(procs)
        res.update(phases)
        return {"summary": summary, "dir": d, "procs": procs, "resources": res, "launcher_wall_s": wall,
                "recorder_nudged": bool(sampler.nudged)}

    @staticmethod
    def error_lines(d):
        """The error lines of a run's process logs (what a failed run said)."""
        why = ""
        logs = os.path.join(d, "logs")
        for lf in sorted(os.listdir(logs)) if os.path.isdir(logs) else []:
            with open(os.path.join(logs, lf), errors="replace") as fl:
                for line in fl:
                    if "[error]" in line or "Assertion" in line or "terminate called" in line or "what():" in line:
                        why += f"{lf}: {line.strip()[:240]}; "
        return why[:1200] or "no error line in the process logs"

    def phases(self, d, m0, m1):
        """Start-up (launch -> first state recorded), run (first -> last state) and shutdown
        (last state -> launcher done) from the recorder's receive times (CLOCK_MONOTONIC)."""
        first = last = None
        for st in glob.glob(os.path.join(d, "*", "state.csv")):
            with open(st, newline="") as f:
                rows = [int(r["recv_ns"]) for r in csv.DictReader(f) if int(r["recv_ns"]) > 0]
            if rows:
                first = rows[0] if first is None else min(first, rows[0])
                last = rows[-1] if last is None else max(last, rows[-1])
        if first is None:
            return {}
        return {"startup_s": (first - m0) * 1e-9, "run_s": (last - first) * 1e-9, "shutdown_s": (m1 - last) * 1e-9}

    @staticmethod
    def read_rows(path):
        with open(path, newline="") as f:
            return list(csv.DictReader(f))

    def loop_dirs(self, run):
        return [(l["name"], os.path.join(run["dir"], l["name"])) for l in run["summary"]["loops"]]

    def lockstep_rate(self, loop_dir):
        """Steps/s of one loop: the plant's k over the recorder's receive time of state k."""
        rows = self.read_rows(os.path.join(loop_dir, "state.csv"))
        rows = [(int(r["k"]), int(r["recv_ns"])) for r in rows if int(r["recv_ns"]) > 0]
        if len(rows) < 2:
            return None, 0
        (k0, t0), (k1, t1) = rows[0], rows[-1]
        return (k1 - k0) / ((t1 - t0) * 1e-9) if t1 > t0 else None, k1 - k0

    def latencies(self, loop_dir):
        rows = self.read_rows(os.path.join(loop_dir, "input.csv"))
        out = []
        for r in rows:
            s, p = int(r["sensor_ns"]), int(r["send_ns"])
            if s > 0 and p > s:
                out.append((p - s) * 1e-3)
        return out

    def step_times(self, loop_dir):
        rows = self.read_rows(os.path.join(loop_dir, "telemetry.csv"))
        return [float(r["step_ns"]) * 1e-3 for r in rows if float(r["step_ns"]) > 0]

    def drop_csv(self, run):
        if self.args.keep_csv:
            return
        for _, d in self.loop_dirs(run):
            shutil.rmtree(d, ignore_errors=True)

    def compute(self, name, scenario, sets):
        """ncs-bench-compute: per-unit computation time of one sample, no middleware."""
        path = os.path.join(self.out, "raw", f"compute_{name}.json")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        cmd = [self.exe("ncs-bench-compute"), scenario, "--json", path, "--quiet", "--steps", "5000"] + [
            x for s in sets for x in ("--set", s)]
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if p.returncode != 0:
            self.errors.append(f"ncs-bench-compute {name}: {p.stderr.strip()}")
            return None
        with open(path) as f:
            return json.load(f)["us"]

    def sim(self, scenario, sets):
        d = os.path.join(self.out, "runs", "ncs-sim")
        os.makedirs(d, exist_ok=True)
        cmd = [self.exe("ncs-sim"), scenario, "--out", d, "--quiet"] + [x for s in sets for x in ("--set", s)]
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if p.returncode != 0:
            self.errors.append(f"ncs-sim: {p.stderr.strip()}")
            return None
        with open(os.path.join(d, "summary.json")) as f:
            s = json.load(f)
        samples = s["loops"][0]["samples"]
        shutil.rmtree(os.path.join(d, s["loops"][0]["name"]), ignore_errors=True)
        return {"samples": samples, "wall_seconds": s["wall_seconds"],
                "steps_per_s": samples / s["wall_seconds"] if s["wall_seconds"] > 0 else None}

    def section_lockstep(self):
        scen = os.path.join(ROOT, "scenarios", "section5.yaml")
        sets = [f"clock.duration={self.m['lockstep_s']}"]
        res = {}
        # The raw ring right before and right after the emulator: the machine is shared, so the
        # ratio compares figures taken minutes, not tens of minutes, apart.
        ring = ["--hops", RING_HOPS, "--samples", max(500, self.m["ring_samples"] // 2), "--warmup", self.m["ring_warmup"]]
        before = self.pingpong("bracket_ring6_before", "ring", ring)
        run = self.emulate("lockstep_section5", scen, sets)
        after = self.pingpong("bracket_ring6_after", "ring", ring)
        res["baseline_ring6"] = bracket(before, after, "steps_per_s")
        if run:
            (name, d), = self.loop_dirs(run)
            rate, steps = self.lockstep_rate(d)
            L = run["summary"]["loops"][0]
            res["shm"] = {"steps_per_s": rate, "steps": steps, "per_hop_us": 1e6 / rate / RING_HOPS if rate else None,
                          "latency_us": L["latency_us"], "resources": run["resources"], "processes": run["procs"],
                          "final_error": L["final_error"], "recorder_wall_seconds": run["summary"]["wall_seconds"]}
            self.drop_csv(run)
        # The study's fastest lossless ring runs SCHED_FIFO: the emulator with the same scheduling
        # (clock.realtime_priority: 10, recording on), bracketed by that ring.
        fring = ring + ["--priority", 10]
        fbefore = frun = fafter = None
        if os.geteuid() == 0:  # SCHED_FIFO needs root (or CAP_SYS_NICE)
            fbefore = self.pingpong("bracket_ring6_fifo_before", "ring", fring)
            frun = self.emulate("lockstep_section5_fifo", scen, sets + ["clock.realtime_priority=10"], no_summary=True)
            fafter = self.pingpong("bracket_ring6_fifo_after", "ring", fring)
        res["fifo"] = {"steps_per_s": self.plant_rate(frun["dir"]) if frun else None,
                       "baseline_ring6": bracket(fbefore, fafter, "steps_per_s")}
        res["fifo"]["ratio"] = ratio(res["fifo"]["steps_per_s"], (res["fifo"]["baseline_ring6"] or {}).get("steps_per_s"))
        if frun:
            self.drop_csv(frun)
        # Recording on against off: pairs of runs alternating on/off (the machine is shared and
        # run-to-run noise is ~10 %: the ratio is that of the medians), the plant's own steps/s
        # from its log. "on" is the default (recording.collect: local, the units write the
        # files); "observer" (the recorder reads every topic, the plant waits for its
        # acknowledgments, window 32) is measured in the same rounds. The recorder's peak RSS
        # (VmHWM) is that of the first recorded run.
        rounds = {"smoke": 1, "quick": 3, "full": 5}.get(self.args.mode, 3)
        rates = {"on": [], "off": [], "observer": []}
        first_on = run
        for i in range(rounds):
            on = run if i == 0 else self.emulate(f"lockstep_section5_on_{i}", scen, sets, no_summary=True)
            off = self.emulate(f"lockstep_section5_norecord_{i}", scen, sets + ["recording.enabled=false"], no_summary=True)
            obs = self.emulate(f"lockstep_section5_observer_{i}", scen, sets + ["recording.collect=observer"],
                               no_summary=True)
            for key, r in (("on", on), ("off", off), ("observer", obs)):
                rate = self.plant_rate(r["dir"]) if r else None
                if rate:
                    rates[key].append(rate)
        med = {k: (statistics.median(v) if v else None) for k, v in rates.items()}
        rec_rss = max((p["peak_rss_mb"] for p in first_on["procs"] if p["role"] == "recorder"),
                      default=None) if first_on else None
        res["recording_on_off"] = {"on_steps_per_s": med["on"], "off_steps_per_s": med["off"],
                                   "observer_steps_per_s": med["observer"], "ratio": ratio(med["on"], med["off"]),
                                   "observer_ratio": ratio(med["observer"], med["off"]), "rounds": rounds,
                                   "all_steps_per_s": rates,
                                   "target_min": TARGETS["recording_on_off_min_ratio"], "recorder_peak_rss_mb": rec_rss,
                                   "steps": int(round(float(self.m["lockstep_s"]) / 0.01))}
        log(f"lockstep recording on (local) {f(med['on'])} steps/s, off {f(med['off'])} steps/s, ratio "
            f"{f(ratio(med['on'], med['off']), '.3f')}; observer {f(med['observer'])} steps/s, ratio "
            f"{f(ratio(med['observer'], med['off']), '.3f')} (medians of {rounds}); recorder peak RSS {f(rec_rss)} MB")
        res["ncs_sim"] = self.sim(scen, sets)
        res["compute_us"] = self.compute("section5", scen, sets)
        self.results["lockstep"] = res
        # Lockstep without data-sharing (dds.data_sharing: false): with reliable readers it stopped
        # after 256 samples per writer (KEEP_ALL history written from the listener, the probe); with
        # the best-effort control readers of the default it runs.
        if self.m["udp_emulator"]:
            run = self.emulate("lockstep_no_datasharing", scen, sets + ["dds.data_sharing=false"], no_summary=True)
            res["no_datasharing"] = {"steps_per_s": self.plant_rate(run["dir"]) if run else None}
            if run:
                self.drop_csv(run)
            run = self.emulate("probe_lockstep_no_datasharing", scen, ["clock.duration=5.0", "dds.data_sharing=false",
                                                                        "dds.lockstep_control=reliable"], probe=True)
            self.results.setdefault("probes", {})["emulator_lockstep_no_datasharing_reliable"] = run

    def section_realtime(self):
        scen = os.path.join(ROOT, "scenarios", "section5_realtime.yaml")
        res = {}
        cases = [(100, "", [], []), (1000, "", [], [])]
        if os.geteuid() == 0:  # SCHED_FIFO for the loop's processes and for the raw chain's stages alike
            cases.append((1000, "_fifo", ["clock.realtime_priority=50"], ["--priority", 50]))
        if self.m["udp_emulator"]:
            cases.append((1000, "_udp", ["dds.shared_memory=false", "dds.data_sharing=false"], ["--shm", 0, "--data-sharing", 0]))
        for hz, suffix, extra, chain_extra in cases:
            sets = [f"clock.period={1.0 / hz}", f"clock.duration={self.m['realtime_s']}"] + extra
            chain = ["--hops", CHAIN_HOPS, "--rate", hz, "--duration", min(self.m["chain_s"], max(2.0, self.m["realtime_s"] / 3)),
                     "--warmup", max(1, int(hz * self.m["chain_warmup_s"]))] + chain_extra
            before = self.pingpong(f"bracket_chain4_{hz}hz{suffix}_before", "chain", chain)
            run = self.emulate(f"realtime_{hz}hz{suffix}", scen, sets)
            after = self.pingpong(f"bracket_chain4_{hz}hz{suffix}_after", "chain", chain)
            baseline = bracket(before, after, "latency_us", "per_hop_us")
            if not run:
                continue
            (name, d), = self.loop_dirs(run)
            lat = self.latencies(d)
            L = run["summary"]["loops"][0]
            st = stats(lat)
            res[f"{hz}hz{suffix}"] = {"rate_hz": hz, "duration_s": self.m["realtime_s"], "latency_us": st,
                              "per_hop_us": {k: (v / CHAIN_HOPS if isinstance(v, float) else v) for k, v in st.items()},
                              "deadline_misses": L["deadline_misses"], "actuator_timeouts": L["actuator_timeouts"],
                              "deadline_misses_by_role": {r: p["deadline_misses"] for r, p in L["processes"].items()},
                              "samples": len(lat), "expected_samples": int(hz * self.m["realtime_s"]),
                              "recorder_latency_us": L["latency_us"], "baseline_chain4": baseline,
                              "resources": run["resources"], "processes": run["procs"]}
            self.drop_csv(run)
        self.results["realtime"] = res

    def section_security(self):
        """DDS Security on (encrypt) against off: the same runs alternating, medians of the rounds."""
        from ncslib.keys import check_keystore, create_keystore
        ks = os.path.join(self.out, "keys")
        rounds = {"smoke": 1, "quick": 3, "full": 5}.get(self.args.mode, 3)
        res = {"rounds": rounds}
        cases = [("lockstep", os.path.join(ROOT, "scenarios", "section5.yaml"), [f"clock.duration={self.m['lockstep_s']}"]),
                 ("realtime_100hz", os.path.join(ROOT, "scenarios", "section5_realtime.yaml"),
                  ["clock.period=0.01", f"clock.duration={self.m['realtime_s']}"])]
        import tempfile
        with tempfile.TemporaryDirectory(prefix="bench-keys-") as tmp:
            for _, scen, sets in cases:
                info = self.ncs.plan(scen, sets + [f"dds.security.keystore={ks}"], os.path.join(tmp, "r.yaml"))
                create_keystore(ks, info["identities"])
                check_keystore(ks, info["identities"], "encrypt")
        secure = ["dds.security.enabled=true", f"dds.security.keystore={ks}"]
        # off_nods: security off, data-sharing off as security turns it off: separates the cost of
        # the cipher from that of losing data-sharing.
        variants = [("off", []), ("on", secure), ("off_nods", ["dds.data_sharing=false"])]
        for case, scen, sets in cases:
            got = {k: [] for k, _ in variants}
            for i in range(rounds):
                order = variants if i % 2 == 0 else list(reversed(variants))
                for key, extra in order:
                    run = self.emulate(f"security_{case}_{key}_{i}", scen, sets + extra, no_summary=(case == "lockstep"))
                    if not run:
                        continue
                    if case == "lockstep":
                        rate = self.plant_rate(run["dir"])
                        if rate:
                            got[key].append(rate)
                    else:
                        (_, d), = self.loop_dirs(run)
                        st = stats(self.latencies(d))
                        got[key].append({"p50": st["p50"], "p99": st["p99"],
                                         "deadline_misses": run["summary"]["loops"][0]["deadline_misses"]})
                    if run.get("summary"):
                        self.drop_csv(run)
            if case == "lockstep":
                med = {k: (statistics.median(v) if v else None) for k, v in got.items()}
                res[case] = {"on_steps_per_s": med["on"], "off_steps_per_s": med["off"],
                             "off_no_datasharing_steps_per_s": med["off_nods"],
                             "ratio_on_over_off": ratio(med["on"], med["off"]),
                             "ratio_on_over_off_no_datasharing": ratio(med["on"], med["off_nods"]), "all": got}
                log(f"security lockstep: on {f(med['on'])} steps/s, off {f(med['off'])} steps/s, ratio "
                    f"{f(ratio(med['on'], med['off']), '.3f')}; off without data-sharing {f(med['off_nods'])} "
                    f"(medians of {rounds})")
            else:
                med = {k: {q: (statistics.median([x[q] for x in v]) if v else None) for q in ("p50", "p99")}
                       for k, v in got.items()}
                res[case] = {"on_us": med["on"], "off_us": med["off"], "off_no_datasharing_us": med["off_nods"],
                             "p50_ratio": ratio(med["on"]["p50"], med["off"]["p50"]),
                             "p99_ratio": ratio(med["on"]["p99"], med["off"]["p99"]),
                             "p50_ratio_no_datasharing": ratio(med["on"]["p50"], med["off_nods"]["p50"]),
                             "p99_ratio_no_datasharing": ratio(med["on"]["p99"], med["off_nods"]["p99"]), "all": got}
                log(f"security realtime 100 Hz: p50 on {f(med['on']['p50'])} us / off {f(med['off']['p50'])} us, "
                    f"p99 on {f(med['on']['p99'])} us / off {f(med['off']['p99'])} us (medians of {rounds})")
        self.results["security"] = res

    def scaling_scenario(self, n):
        with open(os.path.join(ROOT, "scenarios", "bench_scaling.yaml")) as f:
            text = f.read()
        if "replicate: 4" not in text:
            raise SystemExit("run_bench: scenarios/bench_scaling.yaml lost its 'replicate: 4' line")
        path = os.path.join(self.out, "scenarios", f"bench_scaling_{n}.yaml")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, "w") as f:
            f.write(text.replace("replicate: 4", f"replicate: {n}"))
        return path

    def section_scaling(self):
        res = {"lockstep": {}, "realtime": {}}
        cases = [(n, "per-loop" if n <= 4 else "per-role") for n in self.m["scaling"]]
        if self.m["per_role_1"]:
            cases.insert(1, (1, "per-role"))
        for n, layout in cases:
            scen = self.scaling_scenario(n)
            key = f"{n}_{layout}"
            base = [f"dds.layout={layout}"]
            # Lockstep runs as fast as it can: N loops share the machine, so the simulated length
            # shrinks with N beyond 4 loops (same number of loop-steps as 4 loops).
            dur = max(0.3, round(self.m["scaling_lockstep_s"] * min(1.0, 4.0 / n), 1))
            run = self.emulate(f"scaling_lockstep_{key}", scen,
                               base + ["clock.mode=lockstep", f"clock.duration={dur}"])
            if run:
                rates = [self.lockstep_rate(d)[0] for _, d in self.loop_dirs(run)]
                rates = [r for r in rates if r]
                res["lockstep"][key] = {"loops": n, "layout": layout, "duration_s": dur, "steps_per_s_per_loop": stats(rates),
                                        "steps_per_s_total": sum(rates) if rates else None,
                                        "resources": run["resources"], "processes": run["procs"]}
                self.drop_csv(run)
            if n not in self.m["scaling_realtime"]:
                continue
            run = self.emulate(f"scaling_realtime_{key}", scen,
                               base + ["clock.mode=realtime", "clock.period=0.01", f"clock.duration={self.m['scaling_realtime_s']}"])
            if run:
                lat, p99s = [], []
                for _, d in self.loop_dirs(run):
                    l = self.latencies(d)
                    lat += l
                    if l:
                        p99s.append(percentile(l, 99))
                misses = sum(l["deadline_misses"] for l in run["summary"]["loops"])
                res["realtime"][key] = {"loops": n, "layout": layout, "duration_s": self.m["scaling_realtime_s"], "latency_us": stats(lat),
                                        "per_loop_p99_us": stats(p99s), "deadline_misses": misses,
                                        "actuator_timeouts": sum(l["actuator_timeouts"] for l in run["summary"]["loops"]),
                                        "resources": run["resources"], "processes": run["procs"]}
                self.drop_csv(run)
        self.results["scaling"] = res

    def section_order(self):
        scen = os.path.join(ROOT, "scenarios", "bench_order.yaml")
        res = {}
        for n in (2, 4, 8):
            x0 = "[" + ", ".join(["0.4"] + ["0.0"] * (n - 1)) + "]"
            c = "[" + ", ".join(["1.0"] * n) + "]"
            sets = [f"loops.0.plant.order={n}", f"loops.0.plant.x0={x0}", f"loops.0.controller.c={c}",
                    f"clock.duration={self.m['order_s']}"]
            comp = self.compute(f"order_n{n}", scen, sets)
            run = self.emulate(f"order_n{n}", scen, sets)
            if not run:
                continue
            (name, d), = self.loop_dirs(run)
            rate, _ = self.lockstep_rate(d)
            res[f"n{n}"] = {"n": n, "controller_step_us": stats(self.step_times(d)), "steps_per_s": rate,
                            "compute_us": comp, "final_error": run["summary"]["loops"][0]["final_error"],
                            "resources": run["resources"]}
            self.drop_csv(run)
        self.results["order"] = res

    # ---- comparison with the targets
    def targets(self):
        R, t = self.results, {}
        raw = R.get("raw", {})
        ring, chain1k = raw.get("ring6_shm") or {}, raw.get("chain4_1000hz") or {}
        chain100 = raw.get("chain4_100hz") or {}
        ls = (R.get("lockstep") or {}).get("shm") or {}
        rt = R.get("realtime") or {}
        rt1k, rt100 = rt.get("1000hz") or {}, rt.get("100hz") or {}

        def g(d, *path):
            for p in path:
                if not isinstance(d, dict) or d.get(p) is None:
                    return None
                d = d[p]
            return d

        # Baselines taken right around the emulator runs when present (same load), else the raw section's.
        bring = (R.get("lockstep") or {}).get("baseline_ring6")
        if bring and bring.get("steps_per_s"):
            ring = dict(ring, steps_per_s=bring["steps_per_s"])
        for emu, key in ((rt1k, "chain1k"), (rt100, "chain100")):
            b = emu.get("baseline_chain4") if emu else None
            if b and b.get("latency_us"):
                if key == "chain1k":
                    chain1k = dict(chain1k, latency_us=b["latency_us"], per_hop_us=b["per_hop_us"], deadline_misses=b["deadline_misses"])
                else:
                    chain100 = dict(chain100, latency_us=b["latency_us"], per_hop_us=b["per_hop_us"], deadline_misses=b["deadline_misses"])
        ring_hop = 1e6 / ring["steps_per_s"] / RING_HOPS if ring.get("steps_per_s") else None
        t["lockstep_per_hop"] = {"emulator_us": ls.get("per_hop_us"), "raw_ring_us": ring_hop,
                                 "ratio": ratio(ls.get("per_hop_us"), ring_hop), "target_max": TARGETS["per_hop_overhead_max_ratio"]}
        for label, emu, base in (("realtime_1khz_per_hop", rt1k, chain1k), ("realtime_100hz_per_hop", rt100, chain100)):
            t[label] = {"emulator_p50_us": g(emu, "per_hop_us", "p50"), "raw_chain_p50_us": g(base, "per_hop_us", "p50"),
                        "ratio_p50": ratio(g(emu, "per_hop_us", "p50"), g(base, "per_hop_us", "p50")),
                        "emulator_p99_us": g(emu, "per_hop_us", "p99"), "raw_chain_p99_us": g(base, "per_hop_us", "p99"),
                        "ratio_p99": ratio(g(emu, "per_hop_us", "p99"), g(base, "per_hop_us", "p99")),
                        "target_max": TARGETS["per_hop_overhead_max_ratio"]}
        ringo = raw.get("ring6_shm_observer") or {}
        t["lockstep_per_hop"]["raw_ring_observer_us"] = 1e6 / ringo["steps_per_s"] / RING_HOPS if ringo.get("steps_per_s") else None
        t["lockstep_per_hop"]["ratio_to_ring_observer"] = ratio(ls.get("per_hop_us"), t["lockstep_per_hop"]["raw_ring_observer_us"])
        chaino = raw.get("chain4_1000hz_observer") or {}
        t["realtime_1khz_per_hop"]["raw_chain_observer_p99_us"] = g(chaino, "per_hop_us", "p99")
        t["realtime_1khz_per_hop"]["ratio_p99_to_chain_observer"] = ratio(g(rt1k, "per_hop_us", "p99"), g(chaino, "per_hop_us", "p99"))
        t["lockstep_throughput"] = {"emulator_steps_per_s": ls.get("steps_per_s"), "raw_ring_steps_per_s": ring.get("steps_per_s"),
                                    "raw_ring_observer_steps_per_s": ringo.get("steps_per_s"),
                                    "ratio_to_ring_observer": ratio(ls.get("steps_per_s"), ringo.get("steps_per_s")),
                                    "ratio": ratio(ls.get("steps_per_s"), ring.get("steps_per_s")),
                                    "target_min": TARGETS["lockstep_throughput_min_ratio"],
                                    "ncs_sim_steps_per_s": g(R, "lockstep", "ncs_sim", "steps_per_s"),
                                    "ratio_to_ncs_sim": ratio(ls.get("steps_per_s"), g(R, "lockstep", "ncs_sim", "steps_per_s"))}
        st = R.get("study") or {}
        best = st.get("best_lossless") or {}
        t["raw_best_of_os_floor"] = {"best_config": best.get("config"), "best_steps_per_s": best.get("steps_per_s"),
                                     "os_floor_steps_per_s": st.get("os_floor_steps_per_s"), "ratio": best.get("of_os_floor"),
                                     "target_min": TARGETS["raw_best_of_os_floor_min"]}
        # The emulator (recording on) against the best lossless raw ring: the ring right around the
        # emulator run is the default configuration; when the study found another one better, the
        # ratio is scaled by default/best of the study (same rounds).
        # With SCHED_FIFO the best: the emulator with the same scheduling against that ring.
        fifo = g(R, "lockstep", "fifo") or {}
        if best.get("config") == "sched_fifo" and fifo.get("ratio"):
            emu, base, r, how = fifo.get("steps_per_s"), g(fifo, "baseline_ring6", "steps_per_s"), fifo["ratio"], "both SCHED_FIFO 10"
        else:
            scale = st.get("default_of_best") or 1.0
            emu, base, how = ls.get("steps_per_s"), ring.get("steps_per_s"), "default scheduling"
            r = ratio(emu, base) and ratio(emu, base) * scale
        t["lockstep_vs_best_raw"] = {"emulator_steps_per_s": emu, "raw_ring_steps_per_s": base, "how": how,
                                     "default_of_best": st.get("default_of_best"), "best_config": best.get("config"),
                                     "default_ratio": ratio(ls.get("steps_per_s"), ring.get("steps_per_s")),
                                     "ratio": r, "target_min": TARGETS["lockstep_vs_best_raw_min"]}
        t["realtime_1khz_p99"] = {"emulator_p99_us": g(rt1k, "latency_us", "p99"), "raw_chain_p99_us": g(chain1k, "latency_us", "p99"),
                                  "ratio": ratio(g(rt1k, "latency_us", "p99"), g(chain1k, "latency_us", "p99")),
                                  "target_max": TARGETS["realtime_1khz_p99_max_ratio"],
                                  "deadline_misses": rt1k.get("deadline_misses"), "raw_chain_deadline_misses": chain1k.get("deadline_misses"),
                                  "duration_s": rt1k.get("duration_s"), "target_duration_s": 60.0}
        fifo = rt.get("1000hz_fifo")
        if fifo:
            fb = fifo.get("baseline_chain4") or {}
            t["realtime_1khz_p99_fifo"] = {
                "emulator_p99_us": g(fifo, "latency_us", "p99"), "raw_chain_p99_us": g(fb, "latency_us", "p99"),
                "ratio": ratio(g(fifo, "latency_us", "p99"), g(fb, "latency_us", "p99")),
                "target_max": TARGETS["realtime_1khz_p99_max_ratio"], "deadline_misses": fifo.get("deadline_misses"),
                "raw_chain_deadline_misses": fb.get("deadline_misses"), "duration_s": fifo.get("duration_s"),
                "target_duration_s": 60.0, "samples": fifo.get("samples"), "expected_samples": fifo.get("expected_samples")}
        sc = g(R, "scaling", "realtime") or {}
        p1, p16 = g(sc, "1_per-loop", "latency_us", "p99"), g(sc, "16_per-role", "latency_us", "p99")
        p1r = g(sc, "1_per-role", "latency_us", "p99")
        t["scaling_p99_16_over_1"] = {"p99_1_loop_us": p1, "p99_16_loops_us": p16, "ratio": ratio(p16, p1),
                                      "p99_1_loop_per_role_us": p1r, "ratio_same_layout": ratio(p16, p1r),
                                      "target_max": TARGETS["scaling_p99_16_over_1_max"]}
        ran64 = {m: g(R, "scaling", m, "64_per-role") is not None for m in ("lockstep", "realtime")}
        if 64 not in self.m["scaling_realtime"]:
            ran64["realtime"] = None  # not attempted (--smoke)
        t["scaling_64_loops"] = {"lockstep_ran": ran64["lockstep"], "realtime_ran": ran64["realtime"],
                                 "lockstep_steps_per_s_per_loop_p50": g(R, "scaling", "lockstep", "64_per-role", "steps_per_s_per_loop", "p50"),
                                 "realtime_p99_us": g(R, "scaling", "realtime", "64_per-role", "latency_us", "p99")}
        worst = None
        for sec in ("lockstep", "realtime"):
            for k, v in (R.get(sec) or {}).items():
                if isinstance(v, dict) and "resources" in v and v["resources"].get("processes"):
                    r = v["resources"]
                    if worst is None or r["max_peak_rss_mb"] > worst[0]:
                        worst = (r["max_peak_rss_mb"], r["max_rss_role"], f"{sec}/{k}")
        for mode in ("lockstep", "realtime"):
            for k, v in (g(R, "scaling", mode) or {}).items():
                r = v["resources"]
                if r.get("processes") and (worst is None or r["max_peak_rss_mb"] > worst[0]):
                    worst = (r["max_peak_rss_mb"], r["max_rss_role"], f"scaling/{mode}/{k}")
        raw_rss = [x["vm_hwm_kb"] / 1024.0 for v in raw.values() if v for x in v.get("resources", [])]
        priv = []
        for sec in ("lockstep", "realtime"):
            priv += [v["resources"].get("max_peak_private_mb") for v in (R.get(sec) or {}).values()
                     if isinstance(v, dict) and "resources" in v]
        for mode in ("lockstep", "realtime"):
            priv += [v["resources"].get("max_peak_private_mb") for v in (g(R, "scaling", mode) or {}).values()]
        priv = [x for x in priv if x is not None]
        t["rss_per_process"] = {"max_peak_rss_mb": worst[0] if worst else None, "role": worst[1] if worst else None,
                                "run": worst[2] if worst else None, "raw_max_peak_rss_mb": max(raw_rss) if raw_rss else None,
                                "max_peak_private_mb": max(priv) if priv else None,
                                "target_max_mb": TARGETS["rss_mb_max"]}
        for v in t.values():
            v["met"] = met(v)
        self.results["targets"] = t


def bracket(before, after, *keys):
    """Mean of the same baseline taken right before and right after a measurement."""
    runs = [r for r in (before, after) if r]
    if not runs:
        return None
    out = {"runs": len(runs)}
    for k in keys:
        vals = [r[k] for r in runs if r.get(k) is not None]
        if not vals:
            out[k] = None
        elif isinstance(vals[0], dict):
            out[k] = {q: (sum(v[q] for v in vals) / len(vals) if all(isinstance(v.get(q), (int, float)) for v in vals) else None)
                      for q in ("p50", "p90", "p99", "p999", "max", "mean")}
        else:
            out[k] = sum(vals) / len(vals)
    if "latency_us" in keys:
        out["deadline_misses"] = sum(r.get("deadline_misses", 0) for r in runs)
    return out


def met(v):
    if "target_min" in v:
        return None if v.get("ratio") is None else v["ratio"] >= v["target_min"]
    if "target_max_mb" in v:
        return None if v.get("max_peak_rss_mb") is None else v["max_peak_rss_mb"] < v["target_max_mb"]
    if "lockstep_ran" in v:
        return bool(v["lockstep_ran"]) and v["realtime_ran"] is not False
    if "target_max" in v:
        r = v.get("ratio", v.get("ratio_p99"))
        if r is None:
            return None
        ok = r <= v["target_max"]
        if "deadline_misses" in v:
            ok = ok and v["deadline_misses"] == 0
        return ok
    return None
