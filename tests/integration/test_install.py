#!/usr/bin/python3
"""`cmake --install` gives a working emulator without the source tree: the installed `ncs`, run
from another folder with nothing of the build in its environment, runs Section V in lockstep
equal to the installed ncs-sim. The product's programs are installed, the test fixtures
(ncs-inject, ncs-intruder) and the benchmark programs (ncs-bench-*) are not."""
import glob
import os
import shutil
import subprocess
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

PRODUCT = ["ncs", "ncs-plant", "ncs-sensor", "ncs-channel", "ncs-controller", "ncs-actuator", "ncs-record",
           "ncs-sim", "ncs-check", "ncs-bridge", "ncs-bridge-guard", "ncs-kobuki-sim", "ncs-medium", "ncs-mcap"]
NOT_INSTALLED = ["ncs-inject", "ncs-intruder", "ncs-cyclone-intruder"]


class Install(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="ncs-integ-install-")
        cls.prefix = os.path.join(cls.tmp, "prefix")
        p = subprocess.run(["cmake", "--install", t.BUILD, "--prefix", cls.prefix], capture_output=True, text=True)
        if p.returncode != 0:
            raise AssertionError(f"cmake --install failed:\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}")
        # Nothing of the source tree or the build: what a user of the installed emulator has.
        cls.env = {k: v for k, v in os.environ.items() if not k.startswith("NCS_") or k == "NCS_IN_NETNS"}
        cls.env["PATH"] = os.path.join(cls.prefix, "bin") + os.pathsep + os.environ.get("PATH", "")
        cls.work = os.path.join(cls.tmp, "elsewhere")
        os.makedirs(cls.work)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def test_product_installed_fixtures_not(self):
        bin_dir = os.path.join(self.prefix, "bin")
        have = set(os.listdir(bin_dir))
        self.assertEqual([p for p in PRODUCT if p not in have], [], f"not installed; {bin_dir} has {sorted(have)}")
        self.assertEqual([p for p in NOT_INSTALLED if p in have], [], "test fixtures installed")
        self.assertEqual(glob.glob(os.path.join(bin_dir, "ncs-bench-*")), [], "benchmark programs installed")
        self.assertTrue(os.path.exists(os.path.join(t.BIN, "ncs-inject")), "the fixture exists in the build")
        self.assertFalse(os.path.exists(os.path.join(self.prefix, "build")), "the build was installed")

    def test_installed_ncs_runs_from_another_folder(self):
        share = os.path.join(self.prefix, "share", "ncs")
        scen = os.path.join(share, "scenarios", "section5.yaml")
        out, ref = os.path.join(self.work, "out"), os.path.join(self.work, "sim")
        ncs = os.path.join(self.prefix, "bin", "ncs")
        r = subprocess.run([t.PYTHON, ncs, "run", scen, "--out", out, "--no-plot", "--quiet", "--set", "clock.duration=2"],
                           cwd=self.work, env=self.env, capture_output=True, text=True, timeout=300)
        self.assertEqual(r.returncode, 0, f"installed ncs run failed:\n{r.stderr[-3000:]}")
        with open(os.path.join(out, "logs", "plant_qbot.log")) as f:
            first = f.readline()  # "$ <the program> --scenario ..."
        self.assertTrue(first.startswith("$ " + os.path.join(self.prefix, "bin", "ncs-plant")), first)
        s = subprocess.run([os.path.join(self.prefix, "bin", "ncs-sim"), scen, "--out", ref, "--quiet",
                            "--set", "clock.duration=2"], cwd=self.work, env=self.env, capture_output=True, text=True)
        self.assertEqual(s.returncode, 0, s.stderr)
        diff = t.compare_runs(out, ref)
        self.assertGreater(diff.values, 1000)
        self.assertTrue(diff.ok(0.0), f"the installed lockstep run differs from the installed ncs-sim: {diff} "
                                      f"{diff.problems}")


if __name__ == "__main__":
    unittest.main(verbosity=2)
