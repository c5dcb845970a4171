#!/usr/bin/python3
"""The documented scenario fields against the product's own list: every field `ncs-check --fields`
prints (the field lists that decode scenarios) is named in docs/ (a YAML key `name:` of an
example, or `name` in code type), so a field added without a word in the docs fails here."""
import glob
import os
import re
import subprocess
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402


def fields():
    p = subprocess.run([os.path.join(t.BIN, "ncs-check"), "--fields"], capture_output=True, text=True, check=True)
    return [line.split(" ", 1)[0] for line in p.stdout.splitlines() if line.strip()]


def undocumented(paths, text):
    """The paths whose last key appears in `text` neither as a YAML key nor in code type."""
    out = []
    for path in paths:
        key = path.rsplit(".", 1)[-1].replace("[]", "")
        if not re.search(r"(^|[\s`{,.(\[])" + re.escape(key) + r"(\s*:|`|=)", text, re.M):
            out.append(path)
    return out


class DocumentedFields(unittest.TestCase):
    def test_every_field_is_documented(self):
        listed = fields()
        self.assertGreater(len(listed), 100, "ncs-check --fields printed hardly anything")
        docs = "".join(open(p).read() for p in sorted(glob.glob(os.path.join(t.ROOT, "docs", "*.md"))))
        self.assertEqual(undocumented(listed, docs), [], "scenario fields that no page of docs/ names")

    def test_negative_control_an_undocumented_field_is_found(self):
        docs = "networks:\n  bus:\n    mac: fifo   # `queue` too\n"
        self.assertEqual(undocumented(["networks.bus.mac", "networks.bus.queue", "networks.bus.no_such_field"], docs),
                         ["networks.bus.no_such_field"])


if __name__ == "__main__":
    unittest.main(verbosity=2)
