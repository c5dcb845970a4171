#!/usr/bin/python3
"""A generated corpus of broken scenarios: every shipped scenarios/*.yaml, mutated one way at a
time, must be refused by ncs-check with the file, the line and the field in the message, unless
the mutation is genuinely valid (ALLOWED below, one reason per entry), in which case it must be
accepted (so the test cannot pass by refusing everything).

Mutations (from the YAML node positions, so everything else of the file stays as it is):
  - every numeric value (scalars and list entries) set to .nan, .inf, -.inf, 0, -1, 1e300;
  - every key duplicated once (the message names both lines);
  - a tab in the indentation of a few lines;
  - truncation at several byte offsets (a syntax or field error naming the file and a line, or
    a prefix that happens to be valid; never a crash).
A few refused variants also go through `tools/ncs run`: non-zero exit, no process started.

Prints the corpus size and the refused/accepted counts. Environment: NCS_BUILD_DIR, NCS_ROOT.
"""
import glob
import os
import re
import subprocess
import sys
import time
import unittest
from concurrent.futures import ThreadPoolExecutor

import yaml

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

CHECK = os.path.join(t.BIN, "ncs-check")
VALUES = (".nan", ".inf", "-.inf", "0", "-1", "1e300")
LOOP = r"(?:loops\[\d+\]|loop_defaults)"

# (file glob, field regex (the YAML path: a.b[i].c), values, reason): numeric mutations that are valid.
ALLOWED = [
    ("*", LOOP + r"\.controller\.setpoint", ("0", "-1"), "the set point x_s may be any finite value"),
    ("*", LOOP + r"\.plant\.x0\[\d+\]", ("0", "-1"), "any finite initial state"),
    ("*", LOOP + r"\.plant\.theta\[\d+\]", ("0", "-1"), "the true parameter may be any finite value"),
    ("*", LOOP + r"\.controller\.theta_hat0\[\d+\]", ("0",), "a zero initial estimate is inside the ball"),
    ("bench_order.yaml", LOOP + r"\.controller\.theta_hat0\[\d+\]", ("-1",), "||theta_hat0|| = 1 <= L_theta = 1"),
    ("third_order.yaml", LOOP + r"\.controller\.theta_hat0\[\d+\]", ("-1",), "||theta_hat0|| = 1 <= L_theta = 1"),
    ("*", r"recording\.transient", ("0",), "compare from t = 0 on (transient >= 0)"),
    ("*", r"recording\.transient", ("-1",), "-1 means half the duration"),
    ("*", r"recording\.L_(psi|phi)", ("0",), "a Lipschitz constant may be 0 (constant function)"),
    ("*", LOOP + r"\.sensor\.noise_std", ("0",), "no measurement noise"),
    ("*", LOOP + r"\.(sensor|(up|down)link\.network)\.seed", ("0",), "any unsigned seed"),
    ("*", LOOP + r"\.(up|down)link\.network\.(delay|jitter)", ("0",), "no delay / no jitter"),
    ("*", LOOP + r"\.(up|down)link\.network\.(loss_probability|p_good_to_bad|p_bad_to_good|loss_good|loss_bad)",
     ("0",), "a probability of 0"),
    ("*", LOOP + r"\.actuator\.timeout", ("0",), "0 means 5 periods"),
    ("*", LOOP + r"\.actuator\.safe_input", ("0", "-1"), "any finite input (clamped to u_min..u_max)"),
    ("*", r"networks\.[A-Za-z0-9_-]+\.overhead_bits", ("0",), "a medium without frame headers"),
    ("*", LOOP + r"\.(up|down)link\.network\.priority", ("0",), "priority 0: the most urgent"),
    ("*", LOOP + r"\.(up|down)link\.network\.position_(from|to)\[\d\]", ("0", "-1"), "any finite position [m]"),
    ("*", r"networks\.[A-Za-z0-9_-]+\.(tx_power|noise_floor|sensitivity|cca_threshold)", ("0", "-1"), "any power in -300..100 dBm"),
    ("*", r"networks\.[A-Za-z0-9_-]+\.path_loss_exponent", ("0",), "a = 0: no loss with distance"),
    ("*", r"networks\.[A-Za-z0-9_-]+\.seed", ("0",), "any unsigned seed"),
]


def numeric_nodes(node, path, key_line, out):
    """(path, field path for the message, scalar node, line of its key) of every int/float scalar."""
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            p = f"{path}.{k.value}" if path else k.value
            numeric_nodes(v, p, k.start_mark.line, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            numeric_nodes(v, f"{path}[{i}]", key_line, out)
    elif isinstance(node, yaml.ScalarNode) and node.style is None and node.tag in (
            "tag:yaml.org,2002:int", "tag:yaml.org,2002:float"):
        out.append((path, node, key_line))


def mappings(node, path, out):
    """(path of the mapping, mapping node) of every mapping, depth first."""
    if isinstance(node, yaml.MappingNode):
        out.append((path, node))
        for k, v in node.value:
            mappings(v, f"{path}.{k.value}" if path else k.value, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            mappings(v, f"{path}[{i}]", out)
    return out


def field_regex(path):
    """What the message must name for a mutation at `path`: loop indices may change (loop_defaults and
    replicate expand the list), list indices may be left out (c: expected c_2 > 0)."""
    p = re.sub(r"\[\d+\]$", "", path)
    p = re.escape(p)
    p = re.sub(r"^loops\\\[\d+\\\]|^loop_defaults", r"loops\\[\\d+\\]", p)
    return p + r"(\[\d+\])*:"


class Variant:
    def __init__(self, kind, scenario, text, lines, field, expect_valid=False, reason=None, detail="", may_pass=False):
        self.kind, self.scenario, self.text, self.lines, self.field = kind, scenario, text, lines, field
        self.expect_valid, self.reason, self.detail, self.may_pass = expect_valid, reason, detail, may_pass
        self.path = None
        self.rc = None
        self.stderr = ""


def allowed(fname, path, value):
    for glob_, rx, values, reason in ALLOWED:
        if (glob_ == "*" or glob_ == fname) and value in values and re.fullmatch(rx, path):
            return reason
    return None


def generate(scenario_path):
    fname = os.path.basename(scenario_path)
    with open(scenario_path) as f:
        text = f.read()
    root = yaml.compose(text)
    out = []
    nums = []
    numeric_nodes(root, "", 0, nums)
    for path, node, key_line in nums:
        a, b = node.start_mark.index, node.end_mark.index
        for v in VALUES:
            reason = allowed(fname, path, v)
            lines = {key_line + 1, node.start_mark.line + 1}
            out.append(Variant("number", fname, text[:a] + v + text[b:], lines, field_regex(path),
                               expect_valid=reason is not None, reason=reason, detail=f"{path}={v}"))
    # Duplicated keys.
    for mpath, m in mappings(root, "", []):
        for k, v in m.value:
            path = f"{mpath}.{k.value}" if mpath else k.value
            if isinstance(v, (yaml.MappingNode, yaml.SequenceNode)) and not v.flow_style:
                value_text = "{}" if isinstance(v, yaml.MappingNode) else "[]"
            else:
                value_text = text[v.start_mark.index:v.end_mark.index]
            ks = k.start_mark
            line_start = text.rfind("\n", 0, ks.index) + 1
            first_on_line = text[line_start:ks.index].strip() == ""
            if m.flow_style:  # {a: 1, b: 2} -> {a: 1, a: 1, b: 2}: same line
                new = text[:ks.index] + f"{k.value}: {value_text}, " + text[ks.index:]
                dup_line, first_line = ks.line + 1, ks.line + 1
            elif first_on_line:  # a new line before the key: the original is the second one
                new = text[:line_start] + " " * ks.column + f"{k.value}: {value_text}\n" + text[line_start:]
                dup_line, first_line = ks.line + 2 + value_text.count("\n"), ks.line + 1
            elif v.end_mark.line == ks.line:  # "- name: x": a new line after it
                nl = text.find("\n", v.end_mark.index)
                nl = len(text) if nl < 0 else nl
                new = text[:nl] + "\n" + " " * ks.column + f"{k.value}: {value_text}" + text[nl:]
                dup_line, first_line = ks.line + 2, ks.line + 1
            else:
                continue
            out.append(Variant("duplicate", fname, new, {dup_line}, re.escape(path) + r": duplicate key \(first at line "
                               + str(first_line) + r"\)", detail=path))
    # Tabs in indentation.
    lines = text.split("\n")
    indented = [i for i, l in enumerate(lines) if l.startswith(" ") and l.strip() and not l.strip().startswith("#")]
    for i in sorted({indented[0], indented[len(indented) // 2], indented[-1]}) if indented else []:
        changed = list(lines)
        changed[i] = "\t" + changed[i].lstrip(" ") if i % 2 else changed[i][:1] + "\t" + changed[i][1:]
        out.append(Variant("tab", fname, "\n".join(changed), {i + 1}, r"tab character in indentation", detail=f"line {i + 1}"))
    # Truncation.
    data = text.encode()
    for frac in (0.0, 0.1, 0.25, 0.4, 0.5, 0.6, 0.75, 0.9, 0.97):
        n = int(len(data) * frac)
        cut = data[:n].decode("utf-8", errors="ignore")
        try:
            doc = yaml.safe_load(cut)
            # A valid prefix may pass only if it still is a scenario: a mapping with its loops
            # (an empty file, or one cut before `loops:`, must be refused).
            syntax_ok = isinstance(doc, dict) and bool(doc.get("loops"))
        except yaml.YAMLError:
            syntax_ok = False
        out.append(Variant("truncated", fname, cut, None, "", may_pass=syntax_ok,
                           detail="(empty file)" if n == 0 else f"at byte {n}"))
    return out


def run_check(v, folder, i):
    v.path = os.path.join(folder, f"v{i:05d}-{v.scenario}")
    with open(v.path, "w") as f:
        f.write(v.text)
    p = subprocess.run([CHECK, v.path], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=60)
    v.rc, v.stderr = p.returncode, p.stderr
    return v


class BadScenarios(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.scratch = t.Scratch("bad-scenarios")
        cls.variants = []
        for s in sorted(glob.glob(os.path.join(t.SCENARIOS, "*.yaml"))):
            cls.variants += generate(s)
        t0 = time.time()
        with ThreadPoolExecutor(max_workers=2) as pool:
            list(pool.map(lambda a: run_check(a[1], cls.scratch.path, a[0]), enumerate(cls.variants)))
        cls.seconds = time.time() - t0
        refused = sum(1 for v in cls.variants if v.rc != 0)
        kinds = {}
        for v in cls.variants:
            k = kinds.setdefault(v.kind, [0, 0])
            k[0 if v.rc != 0 else 1] += 1
        print(f"\n  corpus: {len(cls.variants)} variants of {len(glob.glob(os.path.join(t.SCENARIOS, '*.yaml')))} "
              f"scenarios, {refused} refused, {len(cls.variants) - refused} accepted ({cls.seconds:.0f} s)", file=sys.stderr)
        for kind, (r, a) in kinds.items():
            print(f"    {kind}: {r} refused, {a} accepted", file=sys.stderr)
        for v in cls.variants:
            if v.kind == "truncated" and v.rc == 0:
                print(f"    accepted: {v.scenario} truncated {v.detail} (a valid prefix: every key cut off has a default)", file=sys.stderr)

    @classmethod
    def tearDownClass(cls):
        cls.scratch.cleanup()

    def message_names(self, v):
        """The problem of v's message, or None if it names the file, one of the lines and the field."""
        if v.rc != 2:
            return f"exit code {v.rc} (2 expected)"
        if "ncs-check: error: " not in v.stderr:
            return "no 'ncs-check: error:' message"
        if v.lines is None:
            return None if re.search(re.escape(v.path) + r":\d+: ", v.stderr) else "no FILE:LINE"
        if not any(f"{v.path}:{line}: " in v.stderr for line in v.lines):
            return f"no {v.path}:{sorted(v.lines)}"
        if not re.search(v.field, v.stderr):
            return f"field /{v.field}/ not named"
        return None

    def test_shipped_scenarios_are_valid(self):
        for s in sorted(glob.glob(os.path.join(t.SCENARIOS, "*.yaml"))):
            p = subprocess.run([CHECK, s], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            self.assertEqual(p.returncode, 0, p.stderr)

    def test_numbers(self):
        self.check_kind("number")

    def test_duplicate_keys(self):
        self.check_kind("duplicate")

    def test_tabs(self):
        self.check_kind("tab")

    def test_truncation(self):
        self.check_kind("truncated")

    def check_kind(self, kind):
        problems = []
        vs = [v for v in self.variants if v.kind == kind]
        self.assertGreater(len(vs), 0)
        for v in vs:
            what = f"{v.scenario} {v.kind} {v.detail}"
            if v.may_pass and v.rc == 0:
                continue
            if v.expect_valid:
                if v.rc != 0:
                    problems.append(f"{what}: refused, but valid ({v.reason}): {v.stderr.strip()}")
                continue
            problem = self.message_names(v)
            if problem:
                problems.append(f"{what}: {problem}: {v.stderr.strip() or '(accepted)'}")
        self.assertEqual(problems, [], "\n" + "\n".join(problems[:40]) + f"\n({len(problems)} problem(s))")

    def test_allow_list_is_used(self):
        used = {i for v in self.variants if v.kind == "number" and v.expect_valid
                for i, e in enumerate(ALLOWED) if e[3] == v.reason}
        unused = [ALLOWED[i] for i in range(len(ALLOWED)) if i not in used]
        self.assertEqual(unused, [], "allow-list entries that match no variant")

    def test_launcher_starts_nothing(self):
        picks = []
        for kind, detail in (("number", "recording.transient=.nan"), ("duplicate", "clock.period"),
                             ("number", "loops[0].actuator.timeout=-1")):
            picks += [v for v in self.variants if v.kind == kind and v.detail == detail and v.rc != 0][:1]
        self.assertGreaterEqual(len(picks), 2)
        host = t.HostLock(exclusive=False).acquire()
        try:
            for v in picks:
                out = os.path.join(self.scratch.path, "run-" + os.path.basename(v.path))
                p = t.start_launcher(v.path, out, ())
                started = set()
                while p.poll() is None:
                    started |= {os.path.basename(a[0]) for _, a in t.run_processes(out)}
                    time.sleep(0.01)
                r = t.finish_launcher(p, track_shm=False)
                self.assertNotEqual(r.returncode, 0, r.describe())
                self.assertIn(v.path, r.stderr)
                self.assertLessEqual(started, {"ncs-check"}, f"processes started for a bad scenario: {started}")
                self.assertFalse(os.path.exists(os.path.join(out, "logs")))
        finally:
            host.release()


if __name__ == "__main__":
    unittest.main(verbosity=2)
