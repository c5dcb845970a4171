"""The machine a benchmark ran on, and bench.md from bench.json."""
import os
import platform
import subprocess

from .common import RING_HOPS
from .fidelity import fidelity_markdown


# ---------------------------------------------------------------- machine info
def machine_info():
    cpu = "?"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass

    def ver(pkg):
        p = subprocess.run(["dpkg-query", "-W", "-f=${Version}", pkg], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        return p.stdout.strip() or None

    gxx = subprocess.run(["g++", "--version"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True).stdout.split("\n")[0]
    mem = None
    with open("/proc/meminfo") as f:
        for line in f:
            if line.startswith("MemTotal:"):
                mem = int(line.split()[1]) / 1024.0 / 1024.0
    return {"cpu_model": cpu, "cores": os.cpu_count(), "memory_gb": mem, "kernel": platform.release(),
            "hostname": platform.node(), "loadavg_start": os.getloadavg(),
            "versions": {"libfastrtps2.9": ver("libfastrtps2.9"), "libfastcdr1": ver("libfastcdr1"), "g++": ver("g++"),
                         "g++_version": gxx, "python3": platform.python_version()},
            "network_namespace": bool(os.environ.get("NCS_IN_NETNS")),
            "transport": "dds.transport loopback: data-sharing + shared memory + UDPv4 on 127.0.0.1 (emulator default); "
                         "udp variants: dds.shared_memory=false, dds.data_sharing=false"}


# ---------------------------------------------------------------- report
def f(x, spec=".1f"):
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "NO"
    return format(x, spec)


def table(o, title, header):
    """A section heading and a Markdown table's header row (the separator row from its columns)."""
    o.append(f"## {title}\n")
    o.append(header)
    o.append("|" + "---|" * (header.count("|") - 1))


def pct(s):
    """The percentile cells of a latency summary: p50 | p90 | p99 | p99.9 | max."""
    return " | ".join(f(s[q]) for q in ("p50", "p90", "p99", "p999", "max"))


def markdown(R):
    o = []
    M = R["machine"]
    o.append(f"# Benchmark results ({R['mode']}, {R['started']})\n")
    o.append(f"Machine: {M['cpu_model']}, {M['cores']} cores, {f(M['memory_gb'])} GB, kernel {M['kernel']}; load average at start "
             f"{', '.join(f(x, '.2f') for x in M['loadavg_start'])}, at end {', '.join(f(x, '.2f') for x in R.get('loadavg_end', []))}.  ")
    v = M["versions"]
    o.append(f"Fast DDS (libfastrtps2.9) {v['libfastrtps2.9']}, Fast CDR {v['libfastcdr1']}, g++ {v['g++']}; "
             f"private network namespace: {'yes' if M['network_namespace'] else 'no'}; wall time {f(R.get('wall_seconds'), '.0f')} s.\n")
    raw = R.get("results", {}).get("raw") or {}
    if raw:
        table(o, "Raw floor (ncs-bench-pingpong)", "| case | processes | transport | QoS | figure | p50 | p90 | p99 | p99.9 | max | rate |")
        for k, r in raw.items():
            if not r:
                o.append(f"| {k} | failed | | | | | | | | | |")
                continue
            if r["mode"] == "pingpong":
                s, fig, rate = r["one_hop_us"], "one hop = RTT/2 [us]", f"{f(r['round_trips_per_s'], '.0f')} RTT/s"
            elif r["mode"] == "ring":
                s, fig, rate = r["per_hop_us"], "per hop = step/6 [us]", f"{f(r['steps_per_s'], '.0f')} steps/s"
            else:
                s, fig = r["latency_us"], "source->sink, 4 hops [us]"
                rate = f"{f(r['rate_hz'], '.0f')} Hz, {r['deadline_misses']} misses, {f(r['lost'], '.0f')} lost"
            procs = f"{r['processes']} + observer" + (" (polled)" if r.get("observer") == 2 else "") if r.get("observer") else f"{r['processes']}"
            o.append(f"| {k} | {procs} | {r['transport']['label']} | {r['qos']} | {fig} | {pct(s)}"
                     f" | {rate} |")
        o.append("")
    st = R.get("results", {}).get("study") or {}
    if st:
        table(o, f"Raw configuration study: the six-process ring, steps/s as medians of {st['rounds']} interleaved round(s)",
              "| configuration | what | steps/s | of the OS floor | per hop p50 [us] | per hop p99 [us] | sent / received / lost | lossless |")
        for k, c in st["configs"].items():
            counts = "" if c["floor"] else f"{c.get('sent', 0):.0f} / {c.get('received', 0):.0f} / {c.get('lost', 0):.0f}"
            lossless = "" if c["floor"] else f(c.get("lossless"))
            o.append(f"| {k} | {c['what']} | {f(c['steps_per_s'], '.0f')} | {f(c['of_os_floor'], '.3f')} | "
                     f"{f(c['per_hop_p50_us'])} | {f(c['per_hop_p99_us'])} | {counts} | {lossless} |")
        b = st.get("best_lossless") or {}
        o.append(f"\nBest lossless configuration: **{b.get('config')}**, {f(b.get('steps_per_s'), '.0f')} steps/s = "
                 f"{f(b.get('of_os_floor'), '.3f')} of the OS floor ({f(b.get('of_best_os_floor'), '.3f')} of the better floor); "
                 f"the emulator's lockstep default reaches {f(st.get('default_of_best'), '.3f')} of it.\n")
    sec = R.get("results", {}).get("security") or {}
    if sec:
        o.append(f"## DDS Security on (encrypt) against off (medians of {sec['rounds']} alternating rounds)\n")
        o.append("| run | off | off, no data-sharing | on | on / off | on / off without data-sharing |")
        o.append("|---|---|---|---|---|---|")
        ls_ = sec.get("lockstep") or {}
        if ls_:
            o.append(f"| lockstep Section V, steps/s | {f(ls_['off_steps_per_s'])} | {f(ls_.get('off_no_datasharing_steps_per_s'))} | "
                     f"{f(ls_['on_steps_per_s'])} | {f(ls_['ratio_on_over_off'], '.3f')} | "
                     f"{f(ls_.get('ratio_on_over_off_no_datasharing'), '.3f')} |")
        rt = sec.get("realtime_100hz") or {}
        if rt:
            for q in ("p50", "p99"):
                nods = (rt.get("off_no_datasharing_us") or {}).get(q)
                o.append(f"| real time 100 Hz, sensor-to-actuator {q} [us] | {f(rt['off_us'][q])} | {f(nods)} | "
                         f"{f(rt['on_us'][q])} | {f(rt[q + '_ratio'], '.3f')} | {f(rt.get(q + '_ratio_no_datasharing'), '.3f')} |")
        o.append("")
    ls = R.get("results", {}).get("lockstep") or {}
    if ls:
        table(o, "Lockstep throughput (Section V)", "| run | steps/s | per hop [us] | max RSS [MB] | CPU total [%] |")
        for k in ("shm", "udp"):
            r = ls.get(k)
            if r:
                o.append(f"| emulator, {k} | {f(r['steps_per_s'], '.0f')} | {f(r['per_hop_us'])} | "
                         f"{f(r['resources'].get('max_peak_rss_mb'))} ({r['resources'].get('max_rss_role')}) | {f(r['resources'].get('total_cpu_pct'), '.0f')} |")
        bb = ls.get("baseline_ring6")
        if bb and bb.get("steps_per_s"):
            o.append(f"| raw 6-process ring right before/after the emulator (mean of {bb['runs']}) | {f(bb['steps_per_s'], '.0f')} | "
                     f"{f(1e6 / bb['steps_per_s'] / RING_HOPS)} | | |")
        if ls.get("ncs_sim"):
            o.append(f"| ncs-sim (one process, no DDS) | {f(ls['ncs_sim']['steps_per_s'], '.0f')} | | | |")
        if ls.get("compute_us"):
            c = ls["compute_us"]["sample_total"]
            o.append(f"| compute of one sample, all six units (ncs-bench-compute, p50) | | {f(c['p50'], '.2f')} us per sample | | |")
        for k in ("ring6_shm", "ring6_shm_observer", "ring6_shm_observer_polled", "ring6_udp"):
            r = raw.get(k)
            if r:
                obs = {1: " + observer", 2: " + polled observer"}.get(r.get("observer") or 0, "")
                o.append(f"| raw 6-process ring{obs}, {r['transport']['label']}, {r['qos']} QoS | {f(r['steps_per_s'], '.0f')} | "
                         f"{f(1e6 / r['steps_per_s'] / RING_HOPS)} | {f(max(x['vm_hwm_kb'] for x in r['resources']) / 1024)} | |")
        o.append("")
        oo = ls.get("recording_on_off")
        if oo:
            o.append(f"Recording on against off ({oo['steps']} steps, the plant's steps/s, medians of "
                     f"{oo.get('rounds', 1)} alternating rounds): on (units write the files) "
                     f"{f(oo['on_steps_per_s'], '.0f')}, off {f(oo['off_steps_per_s'], '.0f')}, ratio {f(oo['ratio'], '.3f')} "
                     f"(target >= {oo['target_min']}); observer {f(oo.get('observer_steps_per_s'), '.0f')}, ratio "
                     f"{f(oo.get('observer_ratio'), '.3f')}; recorder peak RSS {f(oo['recorder_peak_rss_mb'])} MB.\n")
    rt = R.get("results", {}).get("realtime") or {}
    if rt:
        table(o, "Real time (Section V, sensor-to-actuator latency, 4 hops)", "| run | duration [s] | samples | p50 | p90 | p99 | p99.9 | max [us] | per-hop p50 / p99 [us] | deadline misses | actuator timeouts |")
        def rt_row(label, r, duration="", count="", timeouts=""):
            s, h = r["latency_us"], r["per_hop_us"]
            o.append(f"| {label} | {duration} | {count} | {pct(s)} | {f(h['p50'])} / {f(h['p99'])} | "
                     f"{r['deadline_misses']} | {timeouts} |")

        for k, r in rt.items():
            rt_row(f"emulator {k}", r, f(r["duration_s"], ".0f"), r["latency_us"]["count"], r["actuator_timeouts"])
            bb = r.get("baseline_chain4")
            if bb and bb.get("latency_us"):
                rt_row(f"raw 4-hop chain {k}, right before/after (mean of {bb['runs']})", bb)
            base = raw.get(f"chain4_{k}")
            if base:
                rt_row(f"raw 4-hop chain {k}", base, f(base["duration_s"], ".0f"), base["latency_us"]["count"])
        o.append("")
    sc = R.get("results", {}).get("scaling") or {}
    if sc:
        table(o, "Scaling (N copies of the loop)", "| loops | layout | processes | lockstep steps/s per loop (p50, min) | total steps/s | RT 100 Hz p50 / p99 / max [us] | per-loop p99 max [us] | misses | max RSS (private) [MB] | CPU total [%] | start-up / shutdown [s] |")
        keys = list(dict.fromkeys(list(sc.get("lockstep", {}).keys()) + list(sc.get("realtime", {}).keys())))
        for k in keys:
            a, b = sc.get("lockstep", {}).get(k), sc.get("realtime", {}).get(k)
            any_ = a or b
            pr = any_["resources"].get("processes")
            rss = max([x["resources"].get("max_peak_rss_mb") or 0 for x in (a, b) if x] or [0])
            prv = max([x["resources"].get("max_peak_private_mb") or 0 for x in (a, b) if x] or [0])
            cpu = (b or a)["resources"].get("total_cpu_pct")
            sa = f"{f(a['steps_per_s_per_loop']['p50'], '.0f')}, {f(a['steps_per_s_per_loop']['min'], '.0f')}" if a else "failed"
            tot = f(a["steps_per_s_total"], ".0f") if a else ""
            sb = f"{f(b['latency_us']['p50'])} / {f(b['latency_us']['p99'])} / {f(b['latency_us']['max'])}" if b else "failed"
            o.append(f"| {any_['loops']} | {any_['layout']} | {pr} | {sa} | {tot} | {sb} | {f(b['per_loop_p99_us']['max']) if b else ''} | "
                     f"{b['deadline_misses'] if b else ''} | {f(rss)} ({f(prv)}) | {f(cpu, '.0f')} | "
                     f"{f(any_['resources'].get('startup_s'))} / {f(any_['resources'].get('shutdown_s'))} |")
        o.append("")
    od = R.get("results", {}).get("order") or {}
    if od:
        o.append("## Controller step time against the plant order (lockstep)\n")
        o.append("telemetry step_ns runs from the sample's arrival in the controller to after its command is published "
                 "(controller/controller_node.cpp); ncs-bench-compute times the law alone in a hot loop.\n")
        o.append("| n | steps | telemetry step_ns p50 [us] | p99 | max | law alone p50 [us] (as node / no alloc) | whole sample compute p50 [us] | loop steps/s |")
        o.append("|---|---|---|---|---|---|---|---|")
        for k, r in od.items():
            s = r["controller_step_us"]
            c = r.get("compute_us") or {}
            cn, ca, ct = (c.get(x, {}).get("p50") for x in ("controller_as_node", "controller_no_alloc", "sample_total"))
            o.append(f"| {r['n']} | {s['count']} | {f(s['p50'], '.2f')} | {f(s['p99'], '.2f')} | {f(s['max'], '.2f')} | "
                     f"{f(cn, '.2f')} / {f(ca, '.2f')} | {f(ct, '.2f')} | {f(r['steps_per_s'], '.0f')} |")
        o.append("")
    o += fidelity_markdown(R, f, pct)
    res = []
    for sec in ("lockstep", "realtime"):
        for k, v in (R.get("results", {}).get(sec) or {}).items():
            if isinstance(v, dict) and v.get("resources", {}).get("by_role"):
                res.append((f"{sec} {k}", v["resources"]))
    if res:
        o.append("## Resources per process (sampled from /proc: peak RSS = VmHWM, CPU = (utime+stime) / lifetime)\n")
        roles = []  # as the runs report them (the launcher's order of start), no list of our own
        for _, r in res:
            roles += [role for role in r["by_role"] if role not in roles]
        o.append("| run | " + " | ".join(roles) + " |")
        o.append("|---|" + "---|" * len(roles))
        for name, r in res:
            cells = []
            for role in roles:
                x = r["by_role"].get(role)
                cells.append(f"{f(x['peak_rss_mb'])} MB, {f(x['cpu_pct_mean'], '.0f')} %" if x else "")
            o.append(f"| {name} | " + " | ".join(cells) + " |")
        o.append("")
    T = R.get("results", {}).get("targets") or {}
    if T:
        table(o, "Targets", "| target | measured | ratio | goal | met |")
        t = T.get("lockstep_per_hop", {})
        o.append(f"| per-hop overhead, lockstep | {f(t.get('emulator_us'))} us vs raw ring {f(t.get('raw_ring_us'))} us | {f(t.get('ratio'), '.2f')}x | <= 1.25x | {f(t.get('met'))} |")
        for k, label in (("realtime_1khz_per_hop", "1 kHz"), ("realtime_100hz_per_hop", "100 Hz")):
            t = T.get(k, {})
            o.append(f"| per-hop overhead, real time {label} (p50; p99) | {f(t.get('emulator_p50_us'))}; {f(t.get('emulator_p99_us'))} us vs raw chain "
                     f"{f(t.get('raw_chain_p50_us'))}; {f(t.get('raw_chain_p99_us'))} us | {f(t.get('ratio_p50'), '.2f')}x; {f(t.get('ratio_p99'), '.2f')}x | <= 1.25x | {f(t.get('met'))} |")
        t = T.get("lockstep_throughput", {})
        o.append(f"| lockstep throughput | {f(t.get('emulator_steps_per_s'), '.0f')} vs raw ring {f(t.get('raw_ring_steps_per_s'), '.0f')} steps/s "
                 f"(ring + observer {f(t.get('raw_ring_observer_steps_per_s'), '.0f')}: {f(t.get('ratio_to_ring_observer'), '.2f')}x; "
                 f"ncs-sim {f(t.get('ncs_sim_steps_per_s'), '.0f')}) | {f(t.get('ratio'), '.2f')}x | >= 0.8x | {f(t.get('met'))} |")
        t = T.get("raw_best_of_os_floor", {})
        o.append(f"| best lossless raw ring / OS floor | {t.get('best_config')}: {f(t.get('best_steps_per_s'), '.0f')} vs pipes "
                 f"{f(t.get('os_floor_steps_per_s'), '.0f')} steps/s | {f(t.get('ratio'), '.3f')}x | >= 0.35x | {f(t.get('met'))} |")
        t = T.get("lockstep_vs_best_raw", {})
        o.append(f"| lockstep, recording on / best lossless raw ({t.get('how')}) | {f(t.get('emulator_steps_per_s'), '.0f')} vs ring {f(t.get('raw_ring_steps_per_s'), '.0f')} "
                 f"steps/s (default scheduling: {f(t.get('default_ratio'), '.2f')}x the default ring) | {f(t.get('ratio'), '.2f')}x | >= 0.9x | {f(t.get('met'))} |")
        t = T.get("realtime_1khz_p99", {})
        o.append(f"| 1 kHz p99, {f(t.get('duration_s'), '.0f')} s | {f(t.get('emulator_p99_us'))} us vs raw chain {f(t.get('raw_chain_p99_us'))} us, "
                 f"{t.get('deadline_misses')} deadline misses | {f(t.get('ratio'), '.2f')}x | <= 1.25x, 0 misses over 60 s | {f(t.get('met'))} |")
        t = T.get("realtime_1khz_p99_fifo")
        if t:
            o.append(f"| 1 kHz p99, {f(t.get('duration_s'), '.0f')} s, SCHED_FIFO 50 (both sides) | {f(t.get('emulator_p99_us'))} us vs raw chain "
                     f"{f(t.get('raw_chain_p99_us'))} us, {t.get('deadline_misses')} deadline misses | {f(t.get('ratio'), '.2f')}x | "
                     f"<= 1.25x, 0 misses over 60 s | {f(t.get('met'))} |")
        t = T.get("scaling_p99_16_over_1", {})
        o.append(f"| p99 at 16 loops / 1 loop (100 Hz) | {f(t.get('p99_16_loops_us'))} us / {f(t.get('p99_1_loop_us'))} us "
                 f"(1 loop per-role {f(t.get('p99_1_loop_per_role_us'))} us) | {f(t.get('ratio'), '.2f')}x (same layout {f(t.get('ratio_same_layout'), '.2f')}x) | < 2x | {f(t.get('met'))} |")
        t = T.get("scaling_64_loops", {})
        o.append(f"| 64 loops run | lockstep {f(t.get('lockstep_ran'))}, real time {f(t.get('realtime_ran')) if t.get('realtime_ran') is not None else 'not run'} | | runs | {f(t.get('met'))} |")
        t = T.get("rss_per_process", {})
        o.append(f"| RSS per process | max {f(t.get('max_peak_rss_mb'))} MB ({t.get('role')}, {t.get('run')}); largest private (RssAnon) "
                 f"of any process {f(t.get('max_peak_private_mb'))} MB, the rest is shared memory segments and libraries; raw stage {f(t.get('raw_max_peak_rss_mb'))} MB | | < 30 MB | {f(t.get('met'))} |")
        o.append("")
    pr = R.get("results", {}).get("probes") or {}
    if pr:
        o.append("## Probes (runs expected to fail: lockstep QoS without data-sharing)\n")
        for k, v in pr.items():
            if not v:
                continue
            what = v.get("error") or v.get("errors") or ""
            o.append(f"- {k}: {'failed as expected' if v.get('failed') else 'did NOT fail'} after {f(v.get('seconds'), '.1f')} s"
                     + (f", {v['samples_recorded']} samples recorded" if v.get("samples_recorded") is not None else "")
                     + (f": `{what.strip()[:300]}`" if what else ""))
        o.append("")
    if R.get("recorder_nudged"):
        o.append("## Recorder nudged\n")
        o.append("The recorder of these runs never saw the plant's DONE heartbeat and would have waited for the launcher's "
                 "SIGTERM after 30 s (run marked failed); the benchmark sent it SIGUSR2 (the run is over) 1 s after every other process had exited: "
                 + ", ".join(f"{k} ({v['after_s']:.1f} s)" for k, v in R["recorder_nudged"].items()) + ".\n")
    if R.get("retried"):
        o.append("## Retried runs (failed once, then ran again)\n")
        for r in R["retried"]:
            o.append(f"- {r['run']}: {r['first_attempt']}")
        o.append("")
    if R.get("errors"):
        o.append("## Errors\n")
        for e in R["errors"]:
            o.append(f"- {e}")
        o.append("")
    return "\n".join(o) + "\n"
