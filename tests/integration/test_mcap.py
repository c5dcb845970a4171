"""MCAP recording (recording.format: mcap | both; docs/RECORDING.md), read with Foxglove's own libraries
(@mcap/core, @foxglove/omgidl-parser, @foxglove/omgidl-serialization: tests/mcap/read_mcap.js, installed
by tools/deps.sh with `npm ci`):

- lockstep (the units record, recording.collect: local) and lockstep with the recorder observing (collect:
  observer), real time at 100 Hz: OUT/run.mcap opens with its indexes, has a channel per signal topic
  (schema encoding omgidl named after the type, message encoding cdr), and every message decodes and equals
  its CSV row (every column of the sample, k as the sequence number, recv_ns as log time, send_ns as publish
  time), one message per row;
- kill -9 of every process of a real-time run mid-way: the fragments OUT/mcap/*.mcap read record by record
  (as a reader recovers an unindexed file) give > 0 messages, each equal to its CSV row; `ncs summarize OUT`
  merges them into run.mcap, which opens with its indexes and decodes the same;
- `ncs export OUT --mcap` of a run recorded with recording.format: csv (which writes no MCAP) gives a run.mcap
  whose messages equal the CSV rows and, wall-clock stamps aside, those of the live recording of the same
  scenario; the export of a live run's own CSV files equals that run's run.mcap message for message;
- recording.format: mcap writes no CSV file, the same samples, and a summary (from run.mcap) with every row;
- negative controls: a flipped byte in a chunk fails Foxglove's reader (CRC), a bad recording.format is refused
  with the file, the field and what was expected.
"""
import glob
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

LOCKSTEP = t.scenario("section5.yaml")
REALTIME = t.scenario("section5_realtime.yaml")
READER = os.path.join(t.ROOT, "tests", "mcap", "read_mcap.js")
NODE = shutil.which("node") or "/usr/bin/node"
TYPES = {"state": "ncs::msg::PlantState", "measurement": "ncs::msg::Measurement",
         "measurement_q": "ncs::msg::QuantizedSignal", "command": "ncs::msg::Command",
         "command_q": "ncs::msg::QuantizedSignal", "input": "ncs::msg::AppliedInput",
         "telemetry": "ncs::msg::Telemetry"}
# CSV column prefix -> (message field, element kind) of the vector columns; the scalars map by name.
VECTORS = {"state": [("x", "x"), ("pose_", "pose")], "measurement": [("y", "y")],
           "measurement_q": [("xq", "value"), ("sign", "sign"), ("level", "level")],
           "command_q": [("vq", "value"), ("sign", "sign"), ("level", "level")],
           "telemetry": [("theta_hat", "theta_hat"), ("zq", "z")]}
SCALARS = {"state": ["u_applied"], "measurement_q": ["flags", "source_k", "bits"],
           "command_q": ["flags", "source_k", "bits"], "command": ["v"], "input": ["u", "u_requested", "flags"],
           "telemetry": ["alpha_n", "v", "Vq", "step_ns"], "measurement": []}


def read_mcap(path, mode, jsonl):
    """Foxglove's reader over path: (info dict, [decoded messages]); raises with its error when it fails."""
    p = subprocess.run([NODE, READER, mode, path, jsonl], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                       text=True, timeout=300, cwd=os.path.dirname(READER))
    if p.returncode != 0:
        raise AssertionError(f"read_mcap.js {mode} {path}: exit {p.returncode}: {p.stderr.strip()[-2000:]}")
    info = json.loads(p.stdout.strip().splitlines()[-1])
    with open(jsonl) as f:
        msgs = [json.loads(line) for line in f]
    return info, msgs


def first_chunk(data):
    """Offset of the first Chunk record (op 0x06) of an MCAP file: the records after the magic, by length."""
    at = 8
    while at + 9 <= len(data):
        if data[at] == 0x06:
            return at
        at += 9 + int.from_bytes(data[at + 1:at + 9], "little")
    raise AssertionError("no chunk")


def csv_rows(path):
    """Complete rows of a CSV as dicts (a partial last line of a killed unit is left out)."""
    with open(path) as f:
        text = f.read()
    lines = text[:text.rfind("\n") + 1].splitlines()
    header = lines[0].split(",")
    return [dict(zip(header, line.split(","))) for line in lines[1:]]


def same(csv_text, value):
    if value is None:  # JSON has no NaN: JSON.stringify writes null
        return math.isnan(float(csv_text))
    if isinstance(value, str):  # 64-bit integers come as decimal strings
        return int(csv_text) == int(value)
    return float(csv_text) == value


def mismatches(signal_name, loop, row, m):
    """Columns of the CSV row the decoded message m does not carry exactly (empty: equal)."""
    msg, h = m["message"], m["message"]["header"]
    bad = []
    pairs = [("k", h["k"]), ("t", h["t"]), ("sensor_ns", h["sensor_stamp_ns"]), ("send_ns", h["send_stamp_ns"]),
             ("intended_ns", h["intended_ns"]), ("recv_ns", m["log_time"]), ("send_ns", m["publish_time"])]
    for prefix, field in VECTORS.get(signal_name, []):
        cols = [c for c in row if c.startswith(prefix) and c[len(prefix):].isdigit()] if prefix != "pose_" else \
            ["pose_x", "pose_y", "pose_heading"]
        if len(msg[field]) != len(cols):
            bad.append(f"{field}: {len(msg[field])} elements, {len(cols)} columns")
            continue
        pairs += list(zip(cols, msg[field]))
    pairs += [(c, msg[c]) for c in SCALARS[signal_name]]
    bad += [f"{c}: csv {row[c]} mcap {v}" for c, v in pairs if not same(row[c], v)]
    if int(row["k"]) % (1 << 32) != m["sequence"]:
        bad.append(f"sequence {m['sequence']} != k {row['k']}")
    if h["loop"] != loop:
        bad.append(f"loop {h['loop']}")
    if m["schema"] != TYPES[signal_name]:
        bad.append(f"schema {m['schema']}")
    return bad


class McapTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        if not os.path.isdir(os.path.join(os.path.dirname(READER), "node_modules", "@mcap", "core")):
            raise AssertionError("tests/mcap/node_modules missing: run tools/deps.sh (npm ci in tests/mcap)")

    def setUp(self):
        self.lock = t.HostLock(exclusive=True).acquire()  # real-time runs: alone on the host
        self.scratch = t.Scratch("mcap")

    def tearDown(self):
        self.scratch.cleanup()
        self.lock.release()

    def check_equal(self, out, msgs, complete=True, loop="qbot"):
        """Every decoded message equals its CSV row; complete: and every row has its message."""
        by_topic = {}
        for m in msgs:
            by_topic.setdefault(m["topic"], []).append(m)
        for sig in t.SIGNALS:
            topic = f"ncs/{loop}/{sig}"
            rows = {int(r["k"]): r for r in csv_rows(os.path.join(out, loop, sig + ".csv"))}
            got = by_topic.get(topic, [])
            if complete:
                self.assertEqual(len(got), len(rows), f"{topic}: {len(got)} messages, {len(rows)} CSV rows")
            self.assertGreater(len(got), 0, f"{topic}: no message")
            ks = set()
            for m in got:
                k = int(m["message"]["header"]["k"])
                self.assertNotIn(k, ks, f"{topic}: k {k} twice")
                ks.add(k)
                self.assertIn(k, rows, f"{topic}: message k {k} has no CSV row")
                bad = mismatches(sig, loop, rows[k], m)
                self.assertEqual(bad, [], f"{topic} k {k}")
        return by_topic

    def run_ok(self, scenario, name, sets):
        out = self.scratch.sub(name)
        r = t.run_launcher(scenario, out, sets, timeout=180)
        self.assertEqual(r.returncode, 0, r.describe())
        return out

    def check_run(self, out):
        path = os.path.join(out, "run.mcap")
        self.assertTrue(os.path.exists(path), f"no {path}")
        self.assertFalse(glob.glob(os.path.join(out, "mcap", "*.mcap")), "fragments left after a clean run")
        info, msgs = read_mcap(path, "indexed", self.scratch.sub(os.path.basename(out) + ".jsonl"))
        self.assertEqual(info["topics"], sorted(f"ncs/qbot/{s}" for s in t.SIGNALS), info)
        self.assertEqual(int(info["statistics_messages"]), len(msgs))
        self.assertGreater(info["chunks"], 0)
        self.assertEqual(sorted(info["attachments"]), ["scenario.resolved.yaml", "summary.json"])
        self.assertIn("ncs", info["metadata"])
        self.check_equal(out, msgs)
        return msgs

    def test_lockstep_local_and_export(self):
        out = self.run_ok(LOCKSTEP, "ls", ["clock.duration=3"])
        live = self.check_run(out)
        self.assertEqual(len(live), 7 * 301)
        # The same scenario recorded as CSV only: no MCAP; then exported from the CSV files.
        csv_out = self.run_ok(LOCKSTEP, "ls-csv", ["clock.duration=3", "recording.format=csv"])
        self.assertFalse(os.path.exists(os.path.join(csv_out, "run.mcap")))
        self.assertFalse(os.path.exists(os.path.join(csv_out, "mcap")))
        p = subprocess.run([t.PYTHON, t.LAUNCHER, "export", csv_out, "--mcap"], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True, env=t.env(), timeout=120)
        self.assertEqual(p.returncode, 0, p.stderr)
        exported = self.check_run(csv_out)
        # The export of the CSV re-creates the bytes the middleware carried: the samples of two lockstep runs
        # of one scenario differ only in their wall-clock stamps, so the CDR of each message, stamps aside,
        # must equal the live one's. Compared decoded, field by field, without the *_ns stamps.
        def key(m):
            h = dict(m["message"]["header"])
            for f in ("sensor_stamp_ns", "send_stamp_ns"):
                h.pop(f)
            body = {k: v for k, v in m["message"].items() if k not in ("header", "step_ns")}
            return m["topic"], json.dumps(h, sort_keys=True), json.dumps(body, sort_keys=True)
        self.assertEqual(sorted(map(key, live)), sorted(map(key, exported)))
        # The export of the live run's own CSV files is that run's recording, message for message (times too).
        again = self.scratch.sub("ls-again")
        shutil.copytree(out, again)
        os.remove(os.path.join(again, "run.mcap"))
        p = subprocess.run([t.PYTHON, t.LAUNCHER, "export", again, "--mcap"], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True, env=t.env(), timeout=120)
        self.assertEqual(p.returncode, 0, p.stderr)
        _, re_exported = read_mcap(os.path.join(again, "run.mcap"), "indexed", self.scratch.sub("ls-again.jsonl"))
        canon = lambda ms: sorted(json.dumps(m, sort_keys=True) for m in ms)  # noqa: E731
        self.assertEqual(canon(live), canon(re_exported))
        # recording.format: mcap: no CSV file, the same samples, and the summary computed from run.mcap's rows.
        mcap_out = self.run_ok(LOCKSTEP, "ls-mcap", ["clock.duration=3", "recording.format=mcap"])
        self.assertFalse(glob.glob(os.path.join(mcap_out, "qbot", "*.csv")))
        _, only = read_mcap(os.path.join(mcap_out, "run.mcap"), "indexed", self.scratch.sub("ls-mcap.jsonl"))
        self.assertEqual(sorted(map(key, live)), sorted(map(key, only)))
        with open(os.path.join(out, "summary.json")) as f:
            recs_both = t.loop_summary(json.load(f), "qbot")["records"]
        with open(os.path.join(mcap_out, "summary.json")) as f:
            s_mcap = json.load(f)
        self.assertEqual(s_mcap["status"], "ok", s_mcap.get("reason"))
        recs_mcap = t.loop_summary(s_mcap, "qbot")["records"]
        for sig in t.SIGNALS:
            self.assertEqual(recs_mcap[sig]["rows"], recs_both[sig]["rows"], sig)
            self.assertEqual(recs_mcap[sig]["missing"], 0, sig)

    def test_lockstep_observer(self):
        out = self.run_ok(LOCKSTEP, "ls-obs", ["clock.duration=2", "recording.collect=observer"])
        self.assertEqual(len(self.check_run(out)), 7 * 201)

    def test_realtime(self):
        out = self.run_ok(REALTIME, "rt", ["clock.duration=3"])
        self.check_run(out)

    def test_kill9_realtime(self):
        out = self.scratch.sub("rt-kill")
        p = t.start_launcher(REALTIME, out, ["clock.duration=20"], new_session=True)
        t.wait_for_processes(out, ["ncs-record", "ncs-plant"], timeout=60)
        state = os.path.join(out, "qbot", "state.csv")
        deadline = time.time() + 60
        while time.time() < deadline and not (os.path.exists(state) and os.path.getsize(state) > 20000):
            time.sleep(0.1)
        time.sleep(1.0)
        # Every process of the run at once, the launcher first: nobody merges, nobody closes a file.
        victims = [p.pid] + [pid for pid, _ in t.run_processes(out)]
        for pid in victims:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        t.finish_launcher(p, timeout=30, track_shm=False)
        t.wait_gone(victims)
        subprocess.run([t.PYTHON, t.LAUNCHER, "clean-shm"], env=t.env(), stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, timeout=60)
        self.assertFalse(os.path.exists(os.path.join(out, "run.mcap")))
        fragments = sorted(glob.glob(os.path.join(out, "mcap", "*.mcap")))
        self.assertTrue(fragments, "no MCAP fragments")
        # Recovered by scanning, as a reader does with an unindexed file.
        scanned = []
        for i, f in enumerate(fragments):
            info, msgs = read_mcap(f, "stream", self.scratch.sub(f"frag{i}.jsonl"))
            self.assertFalse(info["footer"], f"{f}: a footer, though its process was killed")
            scanned += msgs
        self.check_equal(out, scanned, complete=False)
        # ncs summarize merges them: run.mcap with its indexes, the same messages.
        sp = subprocess.run([t.PYTHON, t.LAUNCHER, "summarize", out, "--quiet", "--no-plot"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=t.env(), timeout=120)
        self.assertEqual(sp.returncode, 0, sp.stderr)
        info, merged = read_mcap(os.path.join(out, "run.mcap"), "indexed", self.scratch.sub("merged.jsonl"))
        self.check_equal(out, merged, complete=False)
        self.assertEqual(len(merged), len(scanned))
        # Negative control: one flipped byte inside a chunk's records fails Foxglove's reader (CRC).
        bad = self.scratch.sub("bad.mcap")
        with open(os.path.join(out, "run.mcap"), "rb") as f:
            data = bytearray(f.read())
        at = first_chunk(data) + 1 + 8 + 8 + 8 + 8 + 4 + 4 + 8 + 40  # into its first message's bytes
        data[at] ^= 0x20
        with open(bad, "wb") as f:
            f.write(data)
        with self.assertRaisesRegex(AssertionError, "(?i)crc"):
            read_mcap(bad, "indexed", self.scratch.sub("bad.jsonl"))

    def test_bad_format_refused(self):
        out = self.scratch.sub("bad-format")
        r = t.run_launcher(LOCKSTEP, out, ["recording.format=xml"], timeout=60)
        self.assertNotEqual(r.returncode, 0, r.describe())
        self.assertIn("recording.format", r.stderr)
        self.assertIn("expected csv, mcap or both", r.stderr)


if __name__ == "__main__":
    unittest.main(verbosity=2)
