"""Live view of a run in the browser (docs/LIVE.md): a small HTTP server of the standard library
that serves one static page (tools/live/) and a JSON endpoint the page polls about 20 times a
second. The data come from the run's own files, read incrementally (only the bytes added since
the last read, at most every 50 ms whatever the number of viewers, nothing at all without one):
the recorder's and the units' <loop>/<signal>.csv, a shared medium's media/<name>.csv (queueing
delay and drops of each loop's frames), progress.json (simulated time, heartbeat
states, deadline misses), summary.json at the end; plus the launcher's own view of each process
(starting, running, done, failed and why). Rows are decimated to at most MAX_POINTS per series
for the whole run (a fixed stride from the run's length), so the page gets a few kB per poll.

`ncs run SCENARIO --live [PORT]` starts it in a thread of the launcher (nice 10, like the
recorder: the loop gets the CPU first); `ncs view OUT` serves a run folder on its own.
"""
import bisect
import ipaddress
import json
import math
import os
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import parse_qs, urlparse

from .paths import data_path, log
from .procs import exit_text

DEFAULT_PORT = 8765
MAX_POINTS = 2000      # per series, whole run
REFRESH_S = 0.05       # files re-read at most every 50 ms (20 updates a second)
DYGRAPHS = os.environ.get("NCS_DYGRAPHS_DIR", "/usr/share/javascript/dygraphs")
STATE_NAMES = {0: "starting", 1: "ready", 2: "running", 3: "done", 4: "failed"}


class LiveError(Exception):
    pass


def check_bind(addr):
    """--live-bind: an IPv4 or IPv6 address of this host (the default, 127.0.0.1, is loopback only)."""
    try:
        return str(ipaddress.ip_address(addr))
    except ValueError:
        raise LiveError(f"--live-bind '{addr}': expected an IP address (e.g. 127.0.0.1, the default)")


def _floats(line):
    try:
        return [float(x) for x in line.split(",")]
    except ValueError:
        return None


class CsvTail:
    """One growing CSV file: reads only the bytes added since the last call, keeps the header,
    hands complete rows to `emit` once every `stride` rows (the last row of each block; with
    `peak`, the row of the block's largest peak(row)), and always keeps the latest row."""

    def __init__(self, path, stride, emit, peak=None, newer_than=0.0, parse=_floats):
        self.path, self.stride, self.emit, self.peak, self.parse = path, max(1, int(stride)), emit, peak, parse
        self.newer_than, self.ino = newer_than, None  # a file of an earlier run in the same folder is skipped
        self.offset, self.rest, self.header, self.cols = 0, b"", None, {}
        self.count, self.block, self.latest = 0, None, None

    def col(self, name):
        return self.cols.get(name, -1)

    def poll(self):
        try:
            with open(self.path, "rb") as f:
                st = os.fstat(f.fileno())
                if st.st_mtime < self.newer_than:
                    return
                if self.ino is None:
                    self.ino = st.st_ino
                elif st.st_ino != self.ino or st.st_size < self.offset:
                    return  # replaced under us (another run in this folder): keep what was shown
                f.seek(self.offset)
                data = f.read()
        except OSError:
            return
        if not data:
            return
        self.offset += len(data)
        data = self.rest + data
        cut = data.rfind(b"\n")
        if cut < 0:
            self.rest = data
            return
        self.rest = data[cut + 1:]
        lines = data[:cut].decode(errors="replace").split("\n")
        if self.header is None:
            self.header = lines.pop(0).strip().split(",")
            self.cols = {h: i for i, h in enumerate(self.header)}
        n = len(self.header)
        for line in lines:
            if not line:
                continue
            # Parse only what is needed: the rows that end a block (or every row for a peak).
            self.count += 1
            if self.peak is None and self.count % self.stride != 0 and line is not lines[-1]:
                continue
            row = self.parse(line)
            if row is None or len(row) != n:
                continue
            self.latest = row
            if self.peak is not None:
                if self.block is None or self.peak(row) > self.peak(self.block):
                    self.block = row
                if self.count % self.stride == 0:
                    self.emit(self.block)
                    self.block = None
            elif self.count % self.stride == 0:
                self.emit(row)


class Series:
    """Append-only points [t, y1, y2, ...] of one plot line group, each with a global sequence
    number (the page asks for the points after the last one it has)."""

    def __init__(self, labels):
        self.labels, self.seqs, self.points = labels, [], []

    def add(self, seq, point):
        self.seqs.append(seq)
        self.points.append(point)

    def since(self, seq):
        return self.points[bisect.bisect_right(self.seqs, seq):]


def _num(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x


class LoopData:
    """What the page shows of one loop, fed by the tails of its files."""

    def __init__(self, owner, loop, d, rows, bridge):
        self.owner, self.name, self.bridge = owner, loop, bridge
        self.tolerance_us = owner.tolerance_us
        self.series = {}
        self.tails = []
        self.k, self.t = None, None
        rows_state = rows["state"]
        stride = lambda n: max(1, math.ceil(n / MAX_POINTS))  # noqa: E731

        def tail(sig, n, emit, peak=None):
            tl = CsvTail(os.path.join(d, sig + ".csv"), stride(n), emit, peak, owner.started - 1.0)
            self.tails.append((sig, tl))
            return tl

        self.state = tail("state", rows_state, self._state)
        self.meas = tail("measurement", rows["sample"], lambda r: None)
        self.cmd = tail("command", rows["sample"], lambda r: self._pt("u", 0, r, self.cmd, "v"))
        self.cq = tail("command_q", rows["sample"], self._cq)
        self.mq = tail("measurement_q", rows["sample"], lambda r: self._pt("bits", 0, r, self.mq, "bits"))
        self.tel = tail("telemetry", rows["sample"], self._tel)
        self.inp = tail("input", rows["sample"], self._lat, peak=self._lat_of)
        self.new("x", None)
        self.new("u", ["v", "u = Q2(v)", "u applied"])
        self.new("theta", None)
        self.new("zq", ["||z^q||"])
        self.new("latency", ["sensor-to-actuator latency [us]"])
        self.new("lateness", ["applied - intended [us]", "timing tolerance [us]"])
        self.new("bits", ["uplink bits", "downlink bits"])
        self.new("misses", ["deadline misses (all units)"])
        if bridge:
            self.base = tail("base", rows["base"], self._base)
            self.new("base_speed", ["commanded [m/s]", "measured [m/s]"])
            self.new("battery", ["battery [V]"])

    def new(self, name, labels):
        self.series[name] = Series(labels)

    def add(self, name, point):
        self.series[name].add(self.owner.next_seq(), [_num(v) for v in point])

    def _pt(self, name, slot, row, tl, col):
        i, ti = tl.col(col), tl.col("t")
        if i < 0 or ti < 0:
            return
        p = [row[ti]] + [None] * len(self.series[name].labels)
        p[1 + slot] = row[i]
        self.add(name, p)

    def _state(self, r):
        tl = self.state
        h = tl.header
        xs = [r[i] for i, c in enumerate(h) if c.startswith("x") and c[1:].isdigit()]
        z1 = tl.col("z1")
        xsp = (xs[0] - r[z1]) if xs and z1 >= 0 else None  # z_1 = x_1 - x_s
        if self.series["x"].labels is None:
            self.series["x"].labels = [f"x{i + 1}" for i in range(len(xs))] + ["x_s (set point)"]
        self.add("x", [r[tl.col("t")]] + xs + [xsp])

    def _cq(self, r):
        self._pt("u", 1, r, self.cq, "vq1")
        self._pt("bits", 1, r, self.cq, "bits")

    def _tel(self, r):
        tl = self.tel
        th = [r[i] for i, c in enumerate(tl.header) if c.startswith("theta_hat")]
        zq = [r[i] for i, c in enumerate(tl.header) if c.startswith("zq")]
        if self.series["theta"].labels is None:
            self.series["theta"].labels = [f"theta_hat{i + 1}" for i in range(len(th))]
        t = r[tl.col("t")]
        self.add("theta", [t] + th)
        self.add("zq", [t, math.sqrt(sum(z * z for z in zq))])

    def _lat_of(self, r):
        a, b = self.inp.col("send_ns"), self.inp.col("sensor_ns")
        if a < 0 or b < 0 or r[b] <= 0:
            return -1.0
        return (r[a] - r[b]) * 1e-3

    def _lat(self, r):
        t = r[self.inp.col("t")]
        lat = self._lat_of(r)
        self.add("latency", [t, lat if lat >= 0 else None])
        a, b = self.inp.col("send_ns"), self.inp.col("intended_ns")
        if a >= 0 and b >= 0 and r[b] > 0:  # real time: the emulator's own lateness at the actuator
            self.add("lateness", [t, (r[a] - r[b]) * 1e-3, self.tolerance_us])
        self.add("u", [t, None, None, r[self.inp.col("u")]])

    def _base(self, r):
        tl = self.base
        t = r[tl.col("t")]
        self.add("base_speed", [t, r[tl.col("speed_cmd")], r[tl.col("speed_meas")]])
        self.add("battery", [t, r[tl.col("battery")]])

    def poll(self):
        for sig, tl in self.tails:
            try:
                tl.poll()
            except (ArithmeticError, LookupError, ValueError) as e:  # a malformed row: shown, never fatal
                self.owner.problems[f"{self.name}/{sig}.csv"] = f"{type(e).__name__}: {e}"
        src = self.meas.latest or self.state.latest
        tl = self.meas if self.meas.latest else self.state
        if src:
            self.k, self.t = int(src[tl.col("k")]), src[tl.col("t")]

    def files(self):
        return {sig: tl.count for sig, tl in self.tails}


def _frame_row(line):
    """A row of media/<name>.csv: k, channel, offer, start, finish, payload_bits, frame_bits, fate, collisions."""
    f = line.split(",")
    if len(f) != 9:
        return None
    try:
        return [int(f[0]), f[1], float(f[2]), float(f[3]), float(f[4]), int(f[5]), int(f[6]), f[7], int(f[8])]
    except ValueError:
        return None


class MediumFeed:
    """The frames of one shared medium (docs/NETWORKS.md) for the loops attached to it: per loop the
    queueing delay of its uplink and downlink frames (block maxima, at most MAX_POINTS per
    channel) and the running count of its dropped frames."""

    def __init__(self, channels, stride):
        self.channels, self.stride = channels, max(1, int(stride))  # "LOOP.uplink" -> (LoopData, slot)
        self.block, self.count, self.drops = {}, {}, {}

    def __call__(self, r):
        target = self.channels.get(r[1])
        if target is None:
            return
        loop, slot = target
        fate = r[7]
        if fate == "delivered":
            delay = (r[3] - r[2]) * 1e3
            b = self.block.get(r[1])
            if b is None or delay > b[1]:
                self.block[r[1]] = b = (r[2], delay)
            n = self.count[r[1]] = self.count.get(r[1], 0) + 1
            if n % self.stride == 0:
                p = [b[0], None, None]
                p[1 + slot] = b[1]
                loop.add("medium_delay", p)
                self.block[r[1]] = None
        elif fate != "waiting":
            d = self.drops[loop.name] = self.drops.get(loop.name, 0) + 1
            if (d - 1) % self.stride == 0:
                loop.add("medium_drops", [r[2], d])


class RunView:
    """Everything the page shows, for one run folder; thread safe. The launcher updates the
    process states (set_units) and the end (finish); reads happen on the page's requests."""

    def __init__(self, out, launcher=True):
        import yaml
        self.out, self.launcher = out, launcher
        self.started = time.time() if launcher else 0.0
        with open(os.path.join(out, "scenario.resolved.yaml")) as f:
            sc = yaml.safe_load(f)
        clock = sc.get("clock", {})
        self.mode = clock.get("mode", "lockstep")
        self.period = float(clock.get("period", 0.01))
        self.duration = float(clock.get("duration", 1.0))
        self.tolerance_us = float(clock.get("timing_tolerance", 0.1 * self.period)) * 1e6
        n = max(1, round(self.duration / self.period))
        factor = 1.0 if self.mode == "lockstep" else float(clock.get("state_rate_factor", 1.0))
        rows = {"sample": n + 1, "state": int(n * factor) + 1,
                "base": int(self.duration * 60) + 1}  # the base's feedback: 50 Hz
        self.name = sc.get("name", os.path.basename(out))
        self.lock = threading.Lock()
        self.seq = 0
        self.loops = []
        for l in sc.get("loops", []):
            bridge = l.get("plant_process") == "bridge"
            self.loops.append(LoopData(self, l["name"], os.path.join(out, l["name"]), rows, bridge))
        # Shared media: one tail of each frame file, feeding the loops on the medium.
        self.media = []
        by_name = {l.name: l for l in self.loops}
        for mname in sc.get("networks") or {}:
            channels = {}
            for l in sc.get("loops", []):
                for slot, d in enumerate(("uplink", "downlink")):
                    if ((l.get(d) or {}).get("network") or {}).get("medium") == mname:
                        loop = by_name[l["name"]]
                        channels[f"{l['name']}.{d}"] = (loop, slot)
                        if "medium_delay" not in loop.series:
                            loop.new("medium_delay", [f"uplink queue delay [ms] ({mname})",
                                                      f"downlink queue delay [ms] ({mname})"])
                            loop.new("medium_drops", [f"frames dropped ({mname})"])
            if channels:
                feed = MediumFeed(channels, math.ceil(rows["sample"] / MAX_POINTS))
                self.media.append((mname, CsvTail(os.path.join(out, "media", mname + ".csv"), 1, feed, None,
                                                  self.started - 1.0, parse=_frame_row)))
        self.units = {}         # loop -> role -> {"state", "detail"} from the launcher
        self.status, self.reason = ("running" if launcher else "unknown"), ""
        self.progress = {}
        self.problems = {}
        self.requests = 0       # polls answered (docs/LIVE.md: the overhead benchmark checks the viewer's rate)
        self.first_request_ns = self.last_request_ns = 0
        self.last_refresh = 0.0
        self.ended_at = None

    def next_seq(self):
        self.seq += 1
        return self.seq

    # ------------------------------------------------------------ launcher side
    def set_units(self, units):
        with self.lock:
            self.units = units

    def finish(self, status, reason):
        with self.lock:
            self.status, self.reason, self.ended_at = status, reason or "", time.time()
            self.last_refresh = 0.0

    # ------------------------------------------------------------ page side
    def _read_json(self, name):
        try:
            with open(os.path.join(self.out, name)) as f:
                return json.load(f)
        except (OSError, ValueError):
            return None

    def refresh(self):
        now = time.monotonic()
        if now - self.last_refresh < REFRESH_S:
            return
        self.last_refresh = now
        for l in self.loops:
            l.poll()
        for mname, tl in self.media:
            try:
                tl.poll()
            except (ArithmeticError, LookupError, ValueError) as e:
                self.problems[f"media/{mname}.csv"] = f"{type(e).__name__}: {e}"
        p = self._read_json("progress.json")
        if p:
            self.progress = p
        meta = {m.get("name"): m for m in (self.progress.get("meta") or {}).get("loops", [])}
        for l in self.loops:
            procs = (meta.get(l.name) or {}).get("processes") or {}
            misses = sum(int(v.get("deadline_misses", 0)) for v in procs.values())
            s = l.series["misses"]
            t = (self.progress.get("loops") or {}).get(l.name)
            if procs and t is not None and (not s.points or s.points[-1][1] != misses or t - s.points[-1][0] > 0.5):
                l.add("misses", [t, misses])
        if not self.launcher and self.status in ("unknown", "running"):
            summ = self._read_json("summary.json")
            if summ:
                self.status, self.reason = summ.get("status", "ok"), summ.get("reason", "")
                self.summary = summ
            else:
                self.status = "running" if self.progress and not self.progress.get("final") else self.status

    def _unit_states(self, loop):
        """role -> {state, detail}: the launcher's view of the process (started, exited, why),
        refined by the unit's heartbeat state in progress.json (ready, running, done, failed)."""
        meta = {m.get("name"): m for m in (self.progress.get("meta") or {}).get("loops", [])}
        beats = (meta.get(loop) or {}).get("processes") or {}
        mine = self.units.get(loop, {})
        out = {}
        for role in list(mine) + [r for r in beats if r not in mine]:
            u = dict(mine.get(role, {"state": "unknown", "detail": ""}))
            b = beats.get(role)
            if b is not None and u["state"] not in ("failed", "done", "stopped"):
                u["state"] = STATE_NAMES.get(int(b.get("state", 0)), "unknown")
                if u["state"] == "failed" and b.get("detail"):
                    u["detail"] = b["detail"]
            if b is not None:
                u["k"], u["deadline_misses"] = b.get("k"), b.get("deadline_misses")
            out[role] = u
        if not mine and not beats and not self.launcher:
            summ = getattr(self, "summary", None) or {}
            for sl in summ.get("loops", []):
                if sl.get("name") == loop:
                    for role, pr in (sl.get("processes") or {}).items():
                        st = pr.get("state")
                        out[role] = {"state": STATE_NAMES.get(st, str(st)) if isinstance(st, int) else str(st),
                                     "detail": pr.get("detail", ""), "deadline_misses": pr.get("deadline_misses")}
        return out

    def data(self, since):
        with self.lock:
            self.requests += 1
            self.last_request_ns = time.monotonic_ns()  # CLOCK_MONOTONIC, as the records' *_ns stamps
            self.first_request_ns = self.first_request_ns or self.last_request_ns
            self.refresh()
            loops = []
            for l in self.loops:
                loops.append({
                    "name": l.name, "k": l.k, "t": l.t, "bridge": l.bridge,
                    "t_progress": (self.progress.get("loops") or {}).get(l.name),
                    "units": self._unit_states(l.name),
                    "rows": l.files(),
                    "series": {n: {"labels": s.labels, "points": s.since(since)} for n, s in l.series.items()},
                })
            return {"name": self.name, "mode": self.mode, "period": self.period, "duration": self.duration,
                    "status": self.status, "reason": self.reason, "launcher": self.launcher,
                    "final": bool(self.progress.get("final")), "seq": self.seq, "loops": loops,
                    "problems": self.problems,
                    "polls": {"count": self.requests, "first_ns": self.first_request_ns,
                              "last_ns": self.last_request_ns},
                    "server_time": time.time()}


STATIC = {"/": ("index.html", "text/html; charset=utf-8"), "/index.html": ("index.html", "text/html; charset=utf-8"),
          "/live.js": ("live.js", "application/javascript"), "/live.css": ("live.css", "text/css")}
VENDOR = {"/dygraphs/dygraph.min.js": ("dygraph.min.js", "application/javascript"),
          "/dygraphs/dygraph.min.css": ("dygraph.min.css", "text/css")}


def make_handler(view):
    page_dir = data_path("tools", "live")

    class Handler(BaseHTTPRequestHandler):
        server_version = "ncs-live"

        def log_message(self, fmt, *args):  # quiet: no line per poll on the launcher's stderr
            pass

        def send(self, code, body, ctype):
            self.send_response(code)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def do_GET(self):
            u = urlparse(self.path)
            try:
                if u.path == "/api/data":
                    q = parse_qs(u.query)
                    since = int((q.get("since") or ["0"])[0])
                    body = json.dumps(view.data(since), separators=(",", ":"), allow_nan=False).encode()
                    return self.send(200, body, "application/json")
                if u.path in STATIC:
                    name, ctype = STATIC[u.path]
                    path = os.path.join(page_dir, name)
                elif u.path in VENDOR:
                    name, ctype = VENDOR[u.path]
                    path = os.path.join(DYGRAPHS, name)
                else:
                    return self.send(404, b"not found\n", "text/plain")
                with open(path, "rb") as f:
                    return self.send(200, f.read(), ctype)
            except (BrokenPipeError, ConnectionResetError):
                pass
            except (OSError, ValueError) as e:
                try:
                    self.send(500, f"{e}\n".encode(), "text/plain")
                except OSError:
                    pass

    return Handler


class LiveServer:
    """The HTTP server in a daemon thread, its threads at nice 10."""

    def __init__(self, view, port=DEFAULT_PORT, bind="127.0.0.1"):
        self.view = view
        bind = check_bind(bind)
        if not 0 <= int(port) <= 65535:
            raise LiveError(f"--live {port}: expected a TCP port 0..65535 (0: any free port)")
        if not os.path.exists(os.path.join(DYGRAPHS, "dygraph.min.js")):
            raise LiveError(f"{DYGRAPHS}/dygraph.min.js is missing (Debian package libjs-dygraphs: tools/deps.sh)")
        cls = ThreadingHTTPServer
        if ":" in bind:
            import socket

            class V6(ThreadingHTTPServer):
                address_family = socket.AF_INET6
            cls = V6
        try:
            self.httpd = cls((bind, int(port)), make_handler(view))
        except OSError as e:
            raise LiveError(f"live view: cannot listen on {bind}:{port}: {e.strerror or e}"
                            + (" (another viewer or program holds it: choose another with --live PORT)"
                               if e.errno == 98 else ""))
        self.httpd.daemon_threads = True
        host = f"[{bind}]" if ":" in bind else bind
        self.url = f"http://{host}:{self.httpd.server_address[1]}/"
        self.thread = threading.Thread(target=self._serve, name="ncs-live", daemon=True)

    def _serve(self):
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 10)  # this thread and its children
        except (OSError, AttributeError):
            pass
        self.httpd.serve_forever(poll_interval=0.2)

    def start(self):
        self.thread.start()
        log(f"live view: {self.url}")
        return self

    def stop(self):
        self.httpd.shutdown()
        self.httpd.server_close()


def launcher_units(procs, alive, loops, seen, stopping=False):
    """loop -> role -> {state, detail} from the launcher's processes: starting (no sign of life
    yet), running (alive records), done (exit 0), failed (its exit, e.g. killed by SIGKILL) or,
    once the launcher is stopping the run, stopped (by the launcher). `seen` keeps each process's
    end as first observed (the cause of a failure stays "failed")."""
    units = {l: {} for l in loops}
    for p in procs:
        role, _, loop = p.name.partition("/")
        rc = p.poll()
        if p.name in seen:
            st, detail = seen[p.name]
        elif rc is None:
            st = "running" if p.p.pid in alive.last else "starting"
            detail = ""
        else:
            st = "done" if rc == 0 else ("stopped" if stopping else "failed")
            detail = "" if rc == 0 else exit_text(rc) + (" (stopped by the launcher)" if stopping else "")
            seen[p.name] = (st, detail)
        for t in ([loop] if loop else list(loops)):
            if t in units:
                units[t][role] = {"state": st, "detail": detail}
    return units


class LiveRun:
    """The launcher's side of `ncs run --live`: started once the scenario is resolved (before
    any process), told the processes' states every 0.1 s, and the end of the run."""

    def __init__(self, out, port, bind, keep, wait=0.0):
        self.keep = keep
        self.seen = {}
        self.view = RunView(out, launcher=True)
        self.server = LiveServer(self.view, port, bind).start()
        if wait > 0:  # --live-wait: the units start once a page polls (so it sees the run from k = 0)
            log(f"live view: waiting up to {wait:g} s for a browser on {self.server.url}")
            deadline = time.monotonic() + wait
            while self.view.requests == 0 and time.monotonic() < deadline:
                time.sleep(0.05)

    def update(self, procs, alive, loops, stopping=False):
        self.view.set_units(launcher_units(procs, alive, loops, self.seen, stopping))

    def end(self, code, summary, why):
        if summary and summary.get("status") and summary.get("status") != "ok":
            status, reason = summary["status"], summary.get("reason", "")
        elif code == 130:
            status, reason = "interrupted", "; ".join(why)
        elif code != 0:
            status, reason = "failed", "; ".join(why) or (summary or {}).get("reason", "") or f"exit code {code}"
        else:
            status, reason = "ok", ""
        self.view.finish(status, reason)
        if self.keep < 0:
            log(f"live view: run {status}; still serving {self.server.url} (Ctrl-C to stop)")
            try:
                while True:
                    time.sleep(3600)
            except KeyboardInterrupt:
                pass
        elif self.keep > 0:
            try:
                time.sleep(self.keep)  # a page polling 20 times a second gets the end state
            except KeyboardInterrupt:  # Ctrl-C: stop serving now (the run's exit code stands)
                pass
        self.server.stop()
        v = self.view
        log(f"live view: {v.requests} polls answered (CLOCK_MONOTONIC first {v.first_request_ns} ns, "
            f"last {v.last_request_ns} ns)")


def cmd_view(a):
    """`ncs view OUT`: the live page for a run folder (finished, or being written by a run)."""
    if not os.path.exists(os.path.join(a.out, "scenario.resolved.yaml")):
        log(f"view: {a.out}: no scenario.resolved.yaml (not a run folder)")
        raise SystemExit(2)
    try:
        server = LiveServer(RunView(a.out, launcher=False), a.port, a.bind).start()
    except LiveError as e:
        log(str(e))
        raise SystemExit(2)
    log(f"serving {a.out}; Ctrl-C to stop")
    import signal
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        if a.seconds is not None:
            time.sleep(a.seconds)
        else:
            while True:
                time.sleep(3600)
    except KeyboardInterrupt:
        pass
    server.stop()
    return 0


def add_run_options(r):
    """--live [PORT], --live-bind ADDR, --live-keep SECONDS for `ncs run`."""
    r.add_argument("--live", nargs="?", type=int, const=DEFAULT_PORT, metavar="PORT",
                   help=f"serve a live view of the run on http://127.0.0.1:PORT/ (default {DEFAULT_PORT}; "
                        "0: any free port)")
    r.add_argument("--live-bind", default="127.0.0.1", metavar="ADDR",
                   help="address the live view listens on (default 127.0.0.1, this host only)")
    r.add_argument("--live-keep", type=float, default=2.0, metavar="SECONDS",
                   help="keep serving the page this long after the run ended (default 2; -1: until Ctrl-C)")
    r.add_argument("--live-wait", type=float, default=0.0, metavar="SECONDS",
                   help="start the run's processes only once a browser polls the page (at most SECONDS)")


def add_view_command(sub):
    v = sub.add_parser("view", help="serve the live page for a run folder (docs/LIVE.md)")
    v.add_argument("out")
    v.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help=f"TCP port (default {DEFAULT_PORT}; 0: any free port)")
    v.add_argument("--bind", default="127.0.0.1", metavar="ADDR", help="listen address (default 127.0.0.1)")
    v.add_argument("--seconds", type=float, help="stop after this many seconds (default: at Ctrl-C)")
    v.set_defaults(f=cmd_view)


def live_from_args(a, out):
    """The LiveRun of `ncs run` options, or None; a clear error and exit 2 on a bad option."""
    if getattr(a, "live", None) is None:
        if getattr(a, "live_bind", "127.0.0.1") != "127.0.0.1":
            log("--live-bind needs --live [PORT]")
            raise SystemExit(2)
        return None
    try:
        check_bind(a.live_bind)
        if not 0 <= a.live <= 65535:
            raise LiveError(f"--live {a.live}: expected a TCP port 0..65535 (0: any free port)")
    except LiveError as e:
        log(str(e))
        raise SystemExit(2)
    return lambda: LiveRun(out, a.live, a.live_bind, a.live_keep, a.live_wait)
