"""The figures of the launcher's commands, in one place: every figure script (tools/plot.py,
tools/sweep_plot.py) is started here and nowhere else, each in a Python of its own (Debian's
matplotlib, /usr/bin/python3), so a figure that fails never takes a run's data with it.

  run(out)                   the figures of one run (out/figures/)
  compare(out, named_dirs)   runs side by side ("NAME=DIR" each): ncs compare, ncs main
  media_sweep(sweep_json, out)  the loops-on-a-medium sweep (ncs media-sweep)
  sweep(out)                 a sweep's results.csv (ncs sweep)

Each returns the script's exit code.
"""
import subprocess

from .paths import PYTHON, data_path


def _script(name, args):
    return subprocess.run([PYTHON, data_path("tools", name)] + list(args)).returncode


def run(out):
    return _script("plot.py", [out])


def compare(out, named_dirs):
    return _script("plot.py", ["--compare", "--out", out] + list(named_dirs))


def media_sweep(sweep_json, out):
    return _script("plot.py", ["--sweep", sweep_json, "--out", out])


def sweep(out):
    return _script("sweep_plot.py", [out])
