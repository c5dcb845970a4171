"""ncs: launcher of the networked control system emulator.

  ncs main                       run the paper's Section V (Case I and II) and draw Figs. 3-5
  ncs run SCENARIO [--set P=V]   validate, start every process of every loop, supervise, collect
  ncs compare SCENARIO --variant NAME:P=V[,P=V] ...   run variants and overlay them
  ncs sim SCENARIO               in-process reference run (ncs-sim)
  ncs bounds SCENARIO            Theorem 1 calculator (ncs-bounds; --solve delta|c: certified design)
  ncs sweep SCENARIO --grid P=v1,v2 ...   a grid of overrides on ncs-sim or the emulator, local or Dask
  ncs media-sweep SCENARIO       final error against the number of loops on a shared medium
  ncs run SCENARIO --live [PORT] watch it in the browser (127.0.0.1:8765); ncs view OUT: a finished run
  ncs summarize OUT              rebuild OUT/summary.json and the figures from the run's files
  ncs export OUT --mcap          OUT/run.mcap from the run's CSV files (docs/RECORDING.md)
  ncs keys SCENARIO [--keystore DIR] [--force] [--check]   DDS Security keystore of a scenario
  ncs test [--repeat N] [ARGS]   build and run the whole test suite (ARGS go to ctest; --repeat N:
                                 N rounds, every failure listed with its seeds)
  ncs build                      install missing packages (root) and build when stale

Every run gets its own DDS domain (unless the scenario fixes one), its own output folder,
and leaves no process and no shared-memory file behind.
"""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys

from .bootstrap import MAIN_TARGETS, bootstrap, build_seconds, minutes
from .paths import OUT_BASE, binary, build_dir, data_path, log
from .live import add_run_options, add_view_command, live_from_args
from .plan import plan
from .report import summarize
from .shm import clean_shm
from .supervise import run_scenario
from . import figures, media


def cmd_summarize(a):
    """Rebuilds summary.json and the figures of a run folder (an interrupted run too) from its files."""
    bootstrap()
    if not os.path.exists(os.path.join(a.out, "scenario.resolved.yaml")):
        raise SystemExit(f"ncs: {a.out}: no scenario.resolved.yaml (not a run folder)")
    if not summarize(a.out, status=a.status, reason=a.reason, quiet=a.quiet):
        return 1
    with open(os.path.join(a.out, "summary.json")) as f:
        s = json.load(f)
    if not a.quiet:
        print(f"ncs: {os.path.join(a.out, 'summary.json')}: status {s.get('status')}"
              + (f" ({s['reason']})" if s.get("reason") else ""))
    if not a.no_plot:
        return figures.run(a.out)
    return 0


def cmd_export(a):
    """OUT/run.mcap from the CSV files of a run folder (ncs-mcap export; docs/RECORDING.md)."""
    bootstrap()
    if not a.mcap:
        raise SystemExit("ncs export: say what to export to: --mcap (the only format so far)")
    if not os.path.exists(os.path.join(a.out, "scenario.resolved.yaml")):
        raise SystemExit(f"ncs: {a.out}: no scenario.resolved.yaml (not a run folder)")
    return subprocess.run([binary("ncs-mcap"), "export", a.out]).returncode


# ---------------------------------------------------------------- commands
def cmd_run(a):
    bootstrap()
    out = a.out or os.path.join(OUT_BASE, os.path.splitext(os.path.basename(a.scenario))[0])
    code, _ = run_scenario(a.scenario, a.set or [], out, quiet=a.quiet, timeout=a.timeout, plot=not a.no_plot,
                           live=live_from_args(a, out))
    return code


NAME_RE = re.compile(r"[A-Za-z0-9_-]{1,31}")


def check_variant_name(name, where):
    """Variant names become folder names: only [A-Za-z0-9_-], 1-31 characters."""
    if not NAME_RE.fullmatch(name):
        raise SystemExit(f"ncs: {where}: variant name '{name}': expected 1-31 characters from [A-Za-z0-9_-]")
    return name


def parse_variant(v):
    if ":" not in v:
        raise SystemExit(f"ncs: --variant '{v}': expected NAME:PATH=VALUE[,PATH=VALUE...]")
    name, sets = v.split(":", 1)
    return check_variant_name(name, "--variant"), [s for s in sets.split(",") if s]


def write_variant(d, name, scenario, sets):
    """<d>/variant.json: the variant's name, the scenario file and the overrides it runs with, so that
    compare.md names the scenario as run (the resolved file keeps the scenario's own name)."""
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, "variant.json.tmp"), "w") as f:
        json.dump({"variant": name, "scenario_file": os.path.abspath(scenario), "sets": list(sets)}, f, indent=1)
    os.replace(os.path.join(d, "variant.json.tmp"), os.path.join(d, "variant.json"))


def cmd_compare(a, variants=None, out=None, sim=False, targets=None):
    bootstrap(targets=targets)
    out = out or a.out or os.path.join(OUT_BASE, os.path.splitext(os.path.basename(a.scenario))[0] + "-compare")
    if variants is None:
        variants = [parse_variant(v) for v in (a.variant or [])]
        if not variants:
            import tempfile
            with tempfile.TemporaryDirectory(prefix="ncs-plan-") as tmp:
                info = plan(a.scenario, a.set or [], os.path.join(tmp, "resolved.yaml"))
            variants = [(check_variant_name(v["name"], f"{a.scenario}: variants"), v["set"]) for v in info["variants"]]
        if not variants:
            raise SystemExit("ncs: compare needs --variant NAME:PATH=VALUE or a 'variants' list in the scenario")
    dirs, code = [], 0
    for name, sets in variants:
        d = os.path.join(out, name)
        write_variant(d, name, a.scenario, (a.set or []) + sets)
        if sim:
            c = subprocess.run([binary("ncs-sim"), a.scenario, "--out", d, "--quiet"] +
                               [x for s in (a.set or []) + sets for x in ("--set", s)]).returncode
        else:
            c, _ = run_scenario(a.scenario, (a.set or []) + sets, d, quiet=getattr(a, "quiet", False), plot=False,
                                label=name)
        code = code or c
        dirs.append(f"{name}={d}")
    if code == 0:
        figures.compare(out, dirs)
        print(f"ncs: figures and summaries in {out}")
    return code


def cmd_main(a):
    """The paper's Section V: Case I (no quantization) against Case II (logarithmic quantizers)."""
    out = a.out or os.path.join(OUT_BASE, "section5")
    a.scenario = data_path("scenarios", "section5.yaml")
    a.set = a.set or []
    variants = [("case1", ["loops.*.uplink.quantizer.kind=none", "loops.*.downlink.quantizer.kind=none"]),
                ("case2", [])]
    # A stale tree (a fresh clone): only the programs of the two runs are built (overrides may need others).
    code = cmd_compare(a, variants=variants, out=out, targets=None if a.set else MAIN_TARGETS)
    if code == 0:
        subprocess.run([binary("ncs-bounds"), a.scenario, "--json", os.path.join(out, "theorem1.json")],
                       stdout=open(os.path.join(out, "theorem1.txt"), "w"))
        print(f"ncs: Section V figures (fig3_x.png, fig4_v.png, fig5_u.png, ...) and summaries are in {out}")
    return code


def cmd_keys(a):
    """Creates (or extends, or with --force renews) the DDS Security keystore of a scenario; --check verifies it."""
    import tempfile
    from .keys import KeystoreError, check_keystore, create_keystore
    bootstrap()
    sets = list(a.set or [])
    if a.keystore:
        sets.append(f"dds.security.keystore={os.path.abspath(a.keystore)}")
    with tempfile.TemporaryDirectory(prefix="ncs-keys-") as tmp:
        info = plan(a.scenario, sets, os.path.join(tmp, "resolved.yaml"))
    ks, ids = info["security"]["keystore"], info["identities"]
    try:
        if a.check:
            check_keystore(ks, ids, info["security"]["protection"])
            print(f"ncs: {ks}: {len(ids)} identities of {info['name']} verified")
            return 0
        made = create_keystore(ks, ids, force=a.force)
        check_keystore(ks, ids, info["security"]["protection"])
    except KeystoreError as e:
        hint = ("" if a.check or a.force
                else "\n  (files that exist are kept: --force renews the CAs and every identity)")
        log(f"keys: {e}{hint}")
        return 2
    print(f"ncs: keystore {ks}: {len(ids)} identities ({', '.join(i['name'] for i in ids)}); "
          f"{len(made)} file(s) created or renewed")
    return 0


def _run_ctest(ctest):
    if os.geteuid() == 0 and not os.environ.get("NCS_IN_NETNS") and shutil.which("unshare"):
        # DDS tests in a private network namespace: no traffic can leave, parallel runs cannot hear each other.
        script = "ip link set lo up && ip link set lo multicast on && exec \"$@\""
        env = dict(os.environ, NCS_IN_NETNS="1")
        return subprocess.run(["unshare", "-n", "--", "sh", "-c", script, "sh"] + ctest, env=env).returncode
    return subprocess.run(ctest).returncode


SEED_RE = re.compile(r"\b(NCS_\w*SEED)=(\d+)")


def junit_failures(path):
    """[(test name, seeds 'NCS_..._SEED=N' printed in its output)] of the failed tests of a ctest
    --output-junit file."""
    import xml.etree.ElementTree as ET
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        return [(f"(no readable JUnit file {path}: {e})", [])]
    out = []
    for tc in root.iter("testcase"):
        if tc.get("status") in ("fail", "failed") or tc.find("failure") is not None or tc.find("error") is not None:
            text = " ".join((e.text or "") + " " + " ".join(e.attrib.values()) for e in tc.iter())
            seeds = sorted({f"{m.group(1)}={m.group(2)}" for m in SEED_RE.finditer(text)})
            out.append((tc.get("name"), seeds))
    return out


def cmd_test(a):
    """`ncs test [--repeat N] [ctest args]`: the suite (ctest) in a private network namespace;
    with --repeat N it runs N times and lists every failure of every round with its seeds."""
    bootstrap(force=True)
    args = list(a.ctest_args or [])
    repeat = 1
    if args[:1] == ["--repeat"] and len(args) > 1 and args[1].isdigit():
        repeat, args = int(args[1]), args[2:]
    ctest = ["ctest", "--test-dir", build_dir(), "--output-on-failure", "-j", "2"] + args
    if os.geteuid() != 0:
        log("not root: DDS tests run on the loopback transport outside a network namespace")
    if repeat == 1:
        return _run_ctest(ctest)
    failures = []
    for i in range(1, repeat + 1):
        junit = os.path.join(build_dir(), f"test-repeat-{i}.xml")
        log(f"test round {i} of {repeat} (JUnit: {junit})")
        rc = _run_ctest(ctest + ["--output-junit", junit])
        got = junit_failures(junit) if rc != 0 else []
        if rc != 0 and not got:
            got = [(f"(ctest exit {rc})", [])]
        failures += [(i, name, seeds) for name, seeds in got]
    log(f"{repeat} rounds: {len(failures)} failure(s)")
    for i, name, seeds in failures:
        print(f"  round {i}: {name}" + (f"  ({', '.join(seeds)})" if seeds else ""))
    return 1 if failures else 0


def cmd_passthrough(exe):
    def f(a):
        bootstrap()
        return subprocess.run([binary(exe)] + a.args).returncode
    return f


def main():
    ap = argparse.ArgumentParser(prog="ncs", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scenario as separate processes over DDS")
    r.add_argument("scenario")
    r.add_argument("--set", action="append", metavar="PATH=VALUE")
    r.add_argument("--out")
    r.add_argument("--timeout", type=float)
    r.add_argument("--quiet", action="store_true")
    r.add_argument("--no-plot", action="store_true")
    add_run_options(r)
    r.set_defaults(f=cmd_run)
    c = sub.add_parser("compare", help="run variants of a scenario and overlay them")
    c.add_argument("scenario")
    c.add_argument("--variant", action="append", metavar="NAME:PATH=VALUE[,PATH=VALUE]")
    c.add_argument("--set", action="append", metavar="PATH=VALUE")
    c.add_argument("--out")
    c.add_argument("--quiet", action="store_true")
    c.add_argument("--sim", action="store_true", help="use the in-process reference run (fast sweeps)")
    c.set_defaults(f=lambda a: cmd_compare(a, sim=a.sim))
    m = sub.add_parser("main", help="Section V of the paper: Case I vs Case II, Figs. 3-5")
    m.add_argument("--out")
    m.add_argument("--set", action="append", metavar="PATH=VALUE")
    m.add_argument("--quiet", action="store_true")
    m.set_defaults(f=cmd_main)
    t = sub.add_parser("test", help="build and run the test suite")
    t.add_argument("ctest_args", nargs=argparse.REMAINDER)
    t.set_defaults(f=cmd_test)
    b = sub.add_parser("build", help="install packages (root) and build")
    b.set_defaults(f=lambda a: bootstrap(force=True) or 0)
    su = sub.add_parser("summarize", help="rebuild summary.json and the figures of a run folder from its CSV files")
    su.add_argument("out")
    su.add_argument("--status", choices=("ok", "failed"))
    su.add_argument("--reason")
    su.add_argument("--quiet", action="store_true")
    su.add_argument("--no-plot", action="store_true")
    su.set_defaults(f=cmd_summarize)
    ex = sub.add_parser("export", help="convert a run folder's CSV files (OUT/run.mcap with --mcap)")
    ex.add_argument("out")
    ex.add_argument("--mcap", action="store_true", help="write OUT/run.mcap (Foxglove, Lichtblick, PlotJuggler)")
    ex.set_defaults(f=cmd_export)
    add_view_command(sub)
    k = sub.add_parser("keys", help="create or extend the DDS Security keystore of a scenario (docs/SECURITY.md)")
    k.add_argument("scenario")
    k.add_argument("--keystore", help="keystore folder (default: dds.security.keystore, keys/ beside out/)")
    k.add_argument("--set", action="append", metavar="PATH=VALUE")
    k.add_argument("--force", action="store_true", help="renew the CAs and every identity")
    k.add_argument("--check", action="store_true", help="only verify the keystore for the scenario")
    k.set_defaults(f=cmd_keys)
    from .sweep import register as register_sweep
    register_sweep(sub)
    media.register(sub)
    cs = sub.add_parser("clean-shm", help="remove Fast DDS shared-memory files of dead processes")
    cs.set_defaults(f=lambda a: print(f"removed {clean_shm(0.0)} file(s)") or 0)
    for name, exe in (("sim", "ncs-sim"), ("bounds", "ncs-bounds"), ("check", "ncs-check")):
        p = sub.add_parser(name, help=f"run {exe}")
        p.add_argument("args", nargs=argparse.REMAINDER)
        p.set_defaults(f=cmd_passthrough(exe))
    if len(sys.argv) > 1 and sys.argv[1] == "test":  # everything after `test` goes to ctest as is
        a = argparse.Namespace(ctest_args=sys.argv[2:], cmd="test")
        f = cmd_test
    else:
        a = ap.parse_args()
        f = a.f
    if a.cmd not in TIMED:
        sys.exit(f(a) or 0)
    code = 1
    try:
        code = f(a) or 0
    except SystemExit as e:
        code = e.code
    finally:
        print_total(a.cmd, code)
    sys.exit(code)


TIMED = ("main", "compare", "build", "test")  # the commands whose total time closes their output


def print_total(cmd, code):
    """'ncs: main took 8 m 12 s in all (build 4 m 01 s), exit 0': from the start of this process
    (packages, build, runs, figures), the build's share when there was one."""
    import time
    from .wall import process_start_ns
    total = (time.monotonic_ns() - process_start_ns()) / 1e9
    built = f" (build {minutes(build_seconds[0])})" if build_seconds[0] > 0 else ""
    status = "" if code in (0, None) else f", exit {code if isinstance(code, int) else 1}"
    log(f"{cmd} took {minutes(total)} in all{built}{status}")
