"""The raw configuration study (section "study"): the strictly sequential six-process ring of
ncs-bench-pingpong under each middleware configuration, side by side with the OS floor (the
same ring of processes passing a token over pipes), in interleaved rounds so that a change of
the machine's load hits every configuration alike. Each configuration gives steps/s, per-hop
p50/p99 and the counts that prove it lossless (every stage received what its upstream sent, the
middleware reported no lost sample: a sequential ring would stop at the first loss)."""
import os
import statistics

from .common import RING_HOPS, ROOT, log
from .stats import ratio

SCENARIO = os.path.join(ROOT, "scenarios", "section5.yaml")

# name: (what it is, ncs-bench-pingpong arguments). Every DDS case is the lockstep ring of the
# emulator's message types through the emulator's own participant (common/dds_participant.cpp),
# configured by the scenario fields named (so the emulator can run any of them).
CONFIGS = [
    ("datasharing_best_effort", "data-sharing, best-effort control readers (lockstep default)", []),
    ("datasharing_reliable", "data-sharing, reliable readers (the default before)", ["--set", "dds.lockstep_control=reliable"]),
    ("shm_best_effort", "shared-memory transport, no data-sharing, best-effort", ["--data-sharing", 0]),
    ("udp_best_effort", "UDPv4 on 127.0.0.1 only, best-effort", ["--shm", 0, "--data-sharing", 0]),
    ("waitset", "data-sharing, best-effort, a WaitSet thread takes (dds.dispatch: waitset)", ["--set", "dds.dispatch=waitset"]),
    ("two_threads", "data-sharing, best-effort, a worker thread runs callbacks (dds.dispatch: worker)", ["--set", "dds.dispatch=worker"]),
    ("async_publish", "data-sharing, best-effort, asynchronous publishing (dds.publish_mode: async)", ["--set", "dds.publish_mode=async"]),
    ("preallocated", "data-sharing, best-effort, fixed preallocated history (dds.history_memory: preallocated)",
     ["--set", "dds.history_memory=preallocated"]),
    ("dynamic_payloads", "dynamic history memory (no data-sharing: it needs a pool), best-effort",
     ["--set", "dds.history_memory=dynamic"]),
    ("affinity_spread", "data-sharing, best-effort, process i pinned to CPU i mod 2", ["--affinity", "spread"]),
    ("affinity_one", "data-sharing, best-effort, every process on CPU 0", ["--affinity", "one"]),
    ("sched_fifo", "data-sharing, best-effort, SCHED_FIFO priority 10", ["--priority", 10]),
]
FLOORS = [
    ("os_floor", "pipes, no affinity", []),
    ("os_floor_spread", "pipes, process i pinned to CPU i mod 2", ["--affinity", "spread"]),
]


class StudyMixin:
    def section_study(self):
        m = self.m
        ring = ["--hops", RING_HOPS, "--samples", m["ring_samples"], "--warmup", m["ring_warmup"]]
        rounds = 1 if self.args.mode == "smoke" else 2
        # SCHED_FIFO needs root (or CAP_SYS_NICE): left out otherwise, and the report says so.
        configs = [c for c in CONFIGS if c[0] != "sched_fifo" or os.geteuid() == 0]
        got = {name: [] for name, _, _ in FLOORS + configs}
        for r in range(rounds):
            for name, _, extra in FLOORS:
                got[name].append(self.pingpong(f"study_{name}_{r}", "pipe-ring", ring + extra))
            for name, _, extra in configs:
                # Asynchronous publishing is 10 to 30 times slower: a tenth of the samples.
                n = ring if name != "async_publish" else ["--hops", RING_HOPS, "--samples", max(500, m["ring_samples"] // 10),
                                                          "--warmup", max(100, m["ring_warmup"] // 10)]
                got[name].append(self.pingpong(f"study_{name}_{r}", "ring", n + ["--scenario", SCENARIO] + extra))
        res = {"rounds": rounds, "configs": {}, "left_out": [c[0] for c in CONFIGS if c not in configs]}
        for name, what, extra in FLOORS + configs:
            runs = [x for x in got[name] if x]
            rates = [x["steps_per_s"] for x in runs if x.get("steps_per_s")]
            c = {"what": what, "args": [str(a) for a in extra], "runs": len(runs),
                 "steps_per_s": statistics.median(rates) if rates else None, "all_steps_per_s": rates,
                 "per_hop_p50_us": _median(runs, "per_hop_us", "p50"), "per_hop_p99_us": _median(runs, "per_hop_us", "p99"),
                 "floor": name.startswith("os_floor")}
            if not c["floor"]:
                c["sent"] = sum(x.get("sent", 0) for x in runs)
                c["received"] = sum(x.get("received", 0) for x in runs)
                c["lost"] = sum(x.get("lost", 0) for x in runs)
                c["lossless"] = bool(runs) and all(x.get("lossless") for x in runs)
            res["configs"][name] = c
        floor = res["configs"]["os_floor"]["steps_per_s"]
        floor_best = max((res["configs"][n]["steps_per_s"] or 0) for n, _, _ in FLOORS) or None
        for c in res["configs"].values():
            c["of_os_floor"] = ratio(c["steps_per_s"], floor)
        lossless = [(c["steps_per_s"], n) for n, c in res["configs"].items()
                    if not c["floor"] and c.get("lossless") and c["steps_per_s"]]
        best = max(lossless) if lossless else (None, None)
        res["os_floor_steps_per_s"], res["os_floor_best_steps_per_s"] = floor, floor_best
        res["best_lossless"] = {"config": best[1], "steps_per_s": best[0], "of_os_floor": ratio(best[0], floor),
                                "of_best_os_floor": ratio(best[0], floor_best)}
        default = res["configs"]["datasharing_best_effort"]["steps_per_s"]
        res["default_of_best"] = ratio(default, best[0])
        self.results["study"] = res
        log(f"study: OS floor {floor and round(floor)} steps/s; best lossless {best[1]} {best[0] and round(best[0])} steps/s "
            f"({res['best_lossless']['of_os_floor'] and round(res['best_lossless']['of_os_floor'], 3)} of the floor); "
            f"the emulator's default {default and round(default)} steps/s")


def _median(runs, key, q):
    vals = [x[key][q] for x in runs if isinstance(x.get(key), dict) and x[key].get(q) is not None]
    return statistics.median(vals) if vals else None
