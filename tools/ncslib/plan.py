"""The plan of a run from ncs-check: the validated scenario, resolved, and what to start."""
import json
import subprocess
import sys

from .paths import binary


def plan(scenario, sets, resolved):
    cmd = [binary("ncs-check"), scenario, "--resolved", resolved] + [a for s in sets for a in ("--set", s)]
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if p.returncode != 0:
        sys.stderr.write(p.stderr)
        raise SystemExit(2)
    return json.loads(p.stdout)
