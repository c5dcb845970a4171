"""The plan of a run from ncs-check: the validated scenario, resolved, and what to start."""
import json
import os
import subprocess
import sys

from .paths import OUT_BASE, binary


def plan(scenario, sets, resolved):
    cmd = [binary("ncs-check"), scenario, "--resolved", resolved] + [a for s in sets for a in ("--set", s)]
    # A relative dds.security.keystore is beside out/ (docs/SECURITY.md).
    env = dict(os.environ, NCS_KEYSTORE_BASE=os.environ.get("NCS_KEYSTORE_BASE", os.path.dirname(OUT_BASE)))
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    if p.returncode != 0:
        sys.stderr.write(p.stderr)
        raise SystemExit(2)
    return json.loads(p.stdout)
