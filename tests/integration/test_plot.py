#!/usr/bin/python3
"""tools/plot.py on real records: ncs-sim runs Section V Case I (no quantization) and Case II
(logarithmic quantizers) for a few seconds; plot.py draws each run and the comparison (Figs. 3-5),
and its compare.md must carry the numbers of each summary.json. Also: z of the recorded true
state computed here, in Python, from the paper's (8)-(11) and the scenario's gains c (not by the
C++ code) equals the z1..zn columns the C++ side wrote, and its max after the transient equals
the recorder's max ||z|| (n = 2 and n = 4); z columns in the records are plotted as they are,
missing records give a non-zero exit naming the file, and empty CSVs (a run stopped early) do
not crash. (That the gains equal finite differences of (10)-(11) is tests/unit/test_gains.cpp.)

Environment: NCS_BUILD_DIR (build folder with bin/ncs-sim), NCS_ROOT (repository)."""

import csv
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import unittest

import numpy as np

ROOT = os.environ.get("NCS_ROOT") or os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
BUILD = os.environ.get("NCS_BUILD_DIR") or os.path.join(ROOT, "build")
SIM = os.path.join(BUILD, "bin", "ncs-sim")
PLOT = os.path.join(ROOT, "tools", "plot.py")
SCENARIO = os.path.join(ROOT, "scenarios", "section5.yaml")
PYTHON = "/usr/bin/python3"
SHORT = ["--set", "clock.duration=4", "--set", "recording.transient=2"]
CASE1 = ["--set", "loops.*.uplink.quantizer.kind=none", "--set", "loops.*.downlink.quantizer.kind=none"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

sys.dont_write_bytecode = True  # no __pycache__ in the source tree
sys.path.insert(0, os.path.join(ROOT, "tools"))
import plot  # noqa: E402


def paper_z(x, c, setpoint):
    """z of the states x (rows: samples, columns: x_1..x_n) by the paper's (8)-(11) for the chain
    x_i' = x_{i+1} with set point x_s (docs/paper/errata.md: z_1 = x_1 - x_s):
    z_1 = x_1 - x_s, z_i = x_i - alpha_{i-1}; alpha_1 = -c_1 z_1,
    alpha_i = -z_{i-1} - c_i z_i + sum_{k<i} (d alpha_{i-1} / d x_k) x_{k+1}.
    Each alpha_i is linear in e = (x_1 - x_s, x_2, ..., x_n): carried as its coefficient row."""
    n = len(c)
    e = np.array(x, dtype=float)
    e[:, 0] -= setpoint
    unit = np.eye(n)
    zc, alpha = [], np.zeros(n)  # z_i and alpha_{i-1} as coefficient rows over e
    for i in range(n):
        zi = unit[i] - alpha
        zc.append(zi)
        nxt = -c[i] * zi - (zc[i - 1] if i else 0.0)
        for k in range(i):  # d alpha_{i-1} / d x_{k+1} times x_{k+2} (= e_{k+2})
            nxt = nxt + alpha[k] * unit[k + 1]
        alpha = nxt
    return e @ np.array(zc).T


def run(cmd, **kw):
    return subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=300, **kw)


def sim(out, extra=(), scenario=SCENARIO):
    p = run([SIM, scenario, "--out", out, "--quiet"] + SHORT + list(extra))
    if p.returncode != 0:
        raise AssertionError(f"ncs-sim failed ({p.returncode}): {p.stderr}")
    with open(os.path.join(out, "summary.json")) as f:
        return json.load(f)


def plot_cmd(*args):
    return run([PYTHON, PLOT] + list(args))


def md_table(path):
    """compare.md's table as a list of {column: cell}."""
    with open(path) as f:
        lines = [l.strip() for l in f if l.strip().startswith("|")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    rows = []
    for l in lines[2:]:
        cells = [c.strip() for c in l.strip("|").split("|")]
        rows.append(dict(zip(header, cells)))
    return header, rows


class PlotTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        if not os.access(SIM, os.X_OK):
            raise AssertionError(f"{SIM} not built (NCS_BUILD_DIR={BUILD})")
        cls.tmp = tempfile.mkdtemp(prefix="ncs-test-plot-")
        cls.case1 = os.path.join(cls.tmp, "case1")
        cls.case2 = os.path.join(cls.tmp, "case2")
        cls.sum1 = sim(cls.case1, CASE1)
        cls.sum2 = sim(cls.case2)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def assert_figure(self, path_noext):
        png, svg = path_noext + ".png", path_noext + ".svg"
        self.assertTrue(os.path.isfile(png), png)
        self.assertTrue(os.path.isfile(svg), svg)
        with open(png, "rb") as f:
            head = f.read(8)
        self.assertEqual(head, PNG_MAGIC, f"{png}: not a PNG")
        self.assertGreater(os.path.getsize(png), 15000, f"{png}: suspiciously small")
        self.assertGreater(os.path.getsize(svg), 15000, f"{svg}: suspiciously small")
        with open(svg) as f:
            self.assertIn("<svg", f.read(4000), svg)

    # ------------------------------------------------------------------ one run
    def test_single_run_figures(self):
        for d in (self.case1, self.case2):
            p = plot_cmd(d)
            self.assertEqual(p.returncode, 0, p.stderr)
            fig = os.path.join(d, "figures")
            for what in ("x", "v", "u", "theta_hat", "z"):
                self.assert_figure(os.path.join(fig, f"qbot_{what}"))
            # ncs-sim has no wall-clock stamps (sensor_ns = 0): no latency histogram
            self.assertFalse(os.path.exists(os.path.join(fig, "qbot_latency.png")))

    def test_latency_histogram_for_realtime_stamps(self):
        d = os.path.join(self.tmp, "rt")
        shutil.copytree(self.case1, d)
        shutil.rmtree(os.path.join(d, "figures"), ignore_errors=True)
        path = os.path.join(d, "qbot", "input.csv")
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
        h = rows[0]
        i_s, i_e = h.index("sensor_ns"), h.index("send_ns")
        for r in rows[1:]:
            s = 10**15 + int(r[0]) * 10**7
            r[i_s], r[i_e] = str(s), str(s + 250000 + 1000 * (int(r[0]) % 50))
        with open(path, "w", newline="") as f:
            csv.writer(f).writerows(rows)
        p = plot_cmd(d)
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assert_figure(os.path.join(d, "figures", "qbot_latency"))
        lat = plot.Run(d).loops[0].latency_us()
        self.assertEqual(len(lat), len(rows) - 1)
        self.assertAlmostEqual(float(lat.min()), 250.0)

    # ------------------------------------------------------------------ compare
    def test_compare(self):
        out = os.path.join(self.tmp, "cmp")
        p = plot_cmd("--compare", "--out", out, f"Case I={self.case1}", f"Case II={self.case2}")
        self.assertEqual(p.returncode, 0, p.stderr)
        for name in ("fig3_x", "fig4_v", "fig5_u", "fig_theta_hat", "fig_z"):
            self.assert_figure(os.path.join(out, name))
        header, rows = md_table(os.path.join(out, "compare.md"))
        by_run = {r["run"]: r for r in rows}
        self.assertEqual(set(by_run), {"Case I", "Case II"})
        for name, s in (("Case I", self.sum1), ("Case II", self.sum2)):
            row, loop = by_run[name], s["loops"][0]
            self.assertEqual(row["loop"], loop["name"])
            expect = {
                "final error": loop["final_error"],
                "overshoot": loop["overshoot"],
                "max ‖z‖ after transient": loop["max_z_after_transient"],
                "Theorem 1 bound": loop["theorem1"]["bound"],
                "uplink bits ratio": loop["uplink"]["bits_ratio"],
                "downlink bits ratio": loop["downlink"]["bits_ratio"],
                "uplink transmissions": loop["uplink"]["transmissions"],
                "downlink transmissions": loop["downlink"]["transmissions"],
            }
            for col, value in expect.items():
                self.assertIn(col, header)
                if value is None:
                    self.assertEqual(row[col], "n/a", f"{name} {col}")
                else:
                    self.assertAlmostEqual(float(row[col]), float(value), delta=1e-5 * max(1.0, abs(value)),
                                           msg=f"{name} {col}: {row[col]} vs summary.json {value}")
        # the quantized run transmits fewer bits than the unquantized one (Section V's point)
        self.assertLess(float(by_run["Case II"]["uplink bits ratio"]), float(by_run["Case I"]["uplink bits ratio"]))
        self.assertLess(float(by_run["Case II"]["downlink bits ratio"]), float(by_run["Case I"]["downlink bits ratio"]))

    def test_compare_three_runs_has_a_fig5_panel_per_run(self):
        out = os.path.join(self.tmp, "cmp3")
        p = plot_cmd("--compare", "--out", out, f"A={self.case1}", f"B={self.case2}", f"C={self.case2}")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assert_figure(os.path.join(out, "fig5_u"))
        with open(os.path.join(out, "fig5_u.svg")) as f:
            svg = f.read()
        self.assertEqual(svg.count('id="axes_'), 3, "one axes per run in fig 5")
        _, rows = md_table(os.path.join(out, "compare.md"))
        self.assertEqual([r["run"] for r in rows], ["A", "B", "C"])

    # ------------------------------------------------------------------ maths against the C++ side
    def assert_paper_z(self, run_dir, c, setpoint, want_max):
        """z of the recorded true state by (8)-(11), computed here, against the C++ z columns and
        the recorder's max ||z|| after the transient."""
        r = plot.Run(run_dir)
        st = r.loops[0].tables["state"]
        n = len(c)
        x = np.column_stack([st.get(f"x{i + 1}") for i in range(n)])
        z = paper_z(x, c, setpoint)
        cxx = np.column_stack([st.get(f"z{i + 1}") for i in range(n)])
        np.testing.assert_allclose(cxx, z, rtol=1e-9, atol=1e-9, err_msg="the C++ z columns differ from (8)-(11)")
        t = st.get("t")
        got = float(np.max(np.linalg.norm(z, axis=1)[t >= r.transient]))
        self.assertAlmostEqual(got, want_max, delta=1e-9 * max(1.0, want_max))

    def test_z_of_the_paper_matches_records_and_recorder(self):
        for d, s in ((self.case1, self.sum1), (self.case2, self.sum2)):
            self.assert_paper_z(d, [1.5, 0.9], 1.0, s["loops"][0]["max_z_after_transient"])  # section5.yaml

    def test_z_of_the_paper_matches_records_and_recorder_for_n4(self):
        d = os.path.join(self.tmp, "n4")
        os.makedirs(d)
        scen = os.path.join(d, "n4.yaml")
        with open(scen, "w") as f:
            f.write("name: n4\nclock: {mode: lockstep, period: 0.01, duration: 6.0}\n"
                    "recording: {transient: 1.0, lipschitz_region: 1.0}\nloops:\n  - name: four\n"
                    "    plant: {model: nth-order, order: 4, psi: '0', phi: ['-x4*abs(x4)'], theta: [0.1], x0: [0, 0, 0, 0]}\n"
                    "    uplink: {quantizer: {kind: logarithmic, delta: 0.06, y_min: 0.04}}\n"
                    "    controller: {c: [1.1, 1.3, 0.7, 0.9], gamma: 0.1, L_theta: 0.2, theta_hat0: [0.0], setpoint: 1.0}\n"
                    "    downlink: {quantizer: {kind: none}}\n")
        out = os.path.join(d, "run")
        p = run([SIM, scen, "--out", out, "--quiet"])
        self.assertEqual(p.returncode, 0, p.stderr)
        with open(os.path.join(out, "summary.json")) as f:
            want = json.load(f)["loops"][0]["max_z_after_transient"]
        self.assert_paper_z(out, [1.1, 1.3, 0.7, 0.9], 1.0, want)
        p = plot_cmd(out)
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assert_figure(os.path.join(out, "figures", "four_states"))

    def test_z_columns_of_the_records_are_plotted_as_they_are(self):
        """The z1..zn columns of state.csv (z of the true state, written in C++): ||z|| is theirs,
        not recomputed from x and controller.c."""
        d = os.path.join(self.tmp, "zcols")
        shutil.copytree(self.case1, d)
        path = os.path.join(d, self.sum1["loops"][0]["name"], "state.csv")
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
        z1, z2 = rows[0].index("z1"), rows[0].index("z2")
        for i, r in enumerate(rows[1:]):
            r[z1], r[z2] = repr(3.0 * i), repr(4.0 * i)  # ||z|| = 5 i, nothing like the state's
        with open(path, "w", newline="") as f:
            csv.writer(f, lineterminator="\n").writerows(rows)
        z = plot.Run(d).loops[0].z_norm()
        np.testing.assert_allclose(z, 5.0 * np.arange(len(rows) - 1))
        p = plot_cmd(d)
        self.assertEqual(p.returncode, 0, p.stderr)

    def test_records_without_z_columns_plot_without_the_z_figure(self):
        """A state.csv written before the z columns existed: no ||z|| (said on stderr), the rest plots."""
        d = os.path.join(self.tmp, "nozcols")
        shutil.copytree(self.case1, d)
        path = os.path.join(d, self.sum1["loops"][0]["name"], "state.csv")
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
        keep = [i for i, name in enumerate(rows[0]) if not re.fullmatch(r"z\d+", name)]
        self.assertLess(len(keep), len(rows[0]), "ncs-sim wrote no z columns")
        with open(path, "w", newline="") as f:
            csv.writer(f, lineterminator="\n").writerows([[r[i] for i in keep] for r in rows])
        self.assertIsNone(plot.Run(d).loops[0].z_norm())
        p = plot_cmd(d)
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertIn("no z1..z2 columns", p.stderr)

    # ------------------------------------------------------------------ errors and partial runs
    def test_missing_folder_is_named(self):
        missing = os.path.join(self.tmp, "no-such-run")
        p = plot_cmd(missing)
        self.assertNotEqual(p.returncode, 0)
        self.assertIn(missing, p.stderr)
        p = plot_cmd("--compare", "--out", os.path.join(self.tmp, "cmp-missing"), f"I={self.case1}", f"II={missing}")
        self.assertNotEqual(p.returncode, 0)
        self.assertIn(missing, p.stderr)
        self.assertFalse(os.path.exists(os.path.join(self.tmp, "cmp-missing", "compare.md")))

    def test_missing_record_file_is_named(self):
        d = os.path.join(self.tmp, "partial")
        shutil.copytree(self.case2, d)
        os.remove(os.path.join(d, "qbot", "input.csv"))
        os.remove(os.path.join(d, "summary.json"))
        p = plot_cmd(d)
        self.assertNotEqual(p.returncode, 0)
        self.assertIn(os.path.join(d, "qbot", "input.csv"), p.stderr)
        self.assertIn(os.path.join(d, "summary.json"), p.stderr)
        self.assertNotIn("Traceback", p.stderr)

    def test_empty_and_truncated_csvs_do_not_crash(self):
        empty = os.path.join(self.tmp, "empty")
        shutil.copytree(self.case2, empty)
        shutil.rmtree(os.path.join(empty, "figures"), ignore_errors=True)
        for name in os.listdir(os.path.join(empty, "qbot")):
            path = os.path.join(empty, "qbot", name)
            with open(path) as f:
                header = f.readline()
            with open(path, "w") as f:
                f.write("" if name == "telemetry.csv" else header)  # header only, one file without even that
        cut = os.path.join(self.tmp, "cut")
        shutil.copytree(self.case2, cut)
        state = os.path.join(cut, "qbot", "state.csv")
        with open(state) as f:
            text = f.read()
        with open(state, "w") as f:
            f.write(text[: len(text) // 2])  # stopped mid-line
        for d in (empty, cut):
            p = plot_cmd(d)
            self.assertEqual(p.returncode, 0, p.stderr)
            self.assertNotIn("Traceback", p.stderr)
            for what in ("x", "v", "u", "theta_hat", "z"):
                self.assertTrue(os.path.isfile(os.path.join(d, "figures", f"qbot_{what}.png")), f"{d} {what}")
        out = os.path.join(self.tmp, "cmp-empty")
        p = plot_cmd("--compare", "--out", out, f"empty={empty}", f"cut={cut}", f"Case II={self.case2}")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assert_figure(os.path.join(out, "fig5_u"))
        _, rows = md_table(os.path.join(out, "compare.md"))
        self.assertEqual([r["run"] for r in rows], ["empty", "cut", "Case II"])


if __name__ == "__main__":
    unittest.main(verbosity=2)
