"""idl/ncs.idl passes another vendor's IDL compiler unchanged: Eclipse Cyclone DDS's idlc
(Debian cyclonedds-tools) compiles it without an error or a warning (every type states its
extensibility, no two identifiers of a scope differ only in case), and the generated C types
carry the renamed field Vq. A missing idlc fails the test (tools/deps.sh installs it)."""
import os
import shutil
import subprocess
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

IDL = os.path.join(t.ROOT, "idl", "ncs.idl")


class IdlOtherVendors(unittest.TestCase):
    def test_cyclone_idlc_compiles_unchanged(self):
        idlc = shutil.which("idlc")
        self.assertIsNotNone(idlc, "idlc not found: install cyclonedds-tools (tools/deps.sh)")
        d = tempfile.mkdtemp(prefix="ncs-idlc-")
        try:
            p = subprocess.run([idlc, "-o", d, IDL], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               timeout=60)
            self.assertEqual(p.returncode, 0, f"idlc rejected {IDL}:\n{p.stderr}")
            self.assertEqual(p.stderr.strip(), "", f"idlc warned on {IDL}:\n{p.stderr}")
            with open(os.path.join(d, "ncs.h")) as f:
                h = f.read()
            self.assertIn("double Vq;", h)
            for ty in ("PlantState", "Measurement", "QuantizedSignal", "Command", "AppliedInput", "Telemetry",
                       "ChannelStats", "Heartbeat", "RecordAck"):
                self.assertIn(f"ncs_msg_{ty}_desc", h)
        finally:
            shutil.rmtree(d, ignore_errors=True)

    def test_every_type_states_its_extensibility(self):
        with open(IDL) as f:
            lines = [l.strip() for l in f]
        for i, l in enumerate(lines):
            if l.startswith("struct "):
                self.assertIn(lines[i - 1], ("@final", "@appendable", "@mutable"),
                              f"{IDL}:{i + 1}: '{l}' states no extensibility")


if __name__ == "__main__":
    unittest.main(verbosity=2)
