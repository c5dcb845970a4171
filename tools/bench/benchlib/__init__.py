"""The parts of tools/bench/run_bench.py (its entry): common, stats, procs, runner, cleanup, report."""
import os
import sys

# The launcher's package (tools/ncslib): run_scenario, the port formula, shared-memory helpers.
_ROOT = os.environ.get("NCS_ROOT") or os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))))
if os.path.join(_ROOT, "tools") not in sys.path:
    sys.path.insert(0, os.path.join(_ROOT, "tools"))
