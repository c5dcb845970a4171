#!/usr/bin/python3
"""Figures of NCS emulator runs (paper Section V, Figs. 3-5).

  plot.py DIR
      Figures of one run into DIR/figures/ (PNG and SVG), per loop <loop>_<what>:
        x          x_1(t) with the set point (and x_1^q when the uplink quantizes)      cf. Fig. 3
        v          x_2(t) (and x_2^q)                                                  cf. Fig. 4
        u          v(t) (controller output), u(t) = Q2(v(t)) as applied (step)         cf. Fig. 5
        states     all x_i(t) (only for n > 2)
        theta_hat  theta_hat(t) with the true theta and the projection radius L_theta
        z          ||z(t)|| from the true state against the Theorem 1 bound after the transient
        latency    histogram of input.send_ns - sensor_ns (only for real-time runs)

  plot.py --compare --out OUT NAME=DIR [NAME=DIR ...]
      Overlays of the runs into OUT/: fig3_x, fig4_v, fig5_u (one panel per run: u(t) of an
      unquantized run, v(t) and q(u(t)) of a quantized one), fig_theta_hat, fig_z (and
      fig_latency for real-time runs), each .png and .svg, plus compare.md, a table of the
      figures of each run's summary.json. Runs with several loops get one set per loop
      (<fig>_<loop>).

Records read (common/records.cpp): DIR/summary.json, DIR/scenario.resolved.yaml and
DIR/<loop>/{state,command,input,telemetry}.csv (measurement_q.csv when present). A missing
record is an error (exit 2) that names the file; empty CSVs (a run stopped early) give figures
saying "no samples".

||z|| is read from the z1..zn columns of state.csv: z of the true state by (8)-(11) with
z_1 = x_1 - x_s (docs/paper/errata.md), computed in C++ by the controller's own law when the
record is written; nothing here recomputes the gains.
"""

import argparse
import csv
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

PROG = "plot.py"
REQUIRED_CSV = ("state", "command", "input", "telemetry")
OPTIONAL_CSV = ("measurement", "measurement_q", "command_q")
INT_COLUMNS = {"k", "sensor_ns", "send_ns", "recv_ns", "intended_ns", "flags", "source_k", "bits"}
COLORS = ["tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:olive"]
STYLES = ["-", "--", "-.", ":"]


class RecordsError(Exception):
    """A run folder lacks records; the message names what is missing."""


def warn(msg):
    print(f"{PROG}: warning: {msg}", file=sys.stderr)


# --------------------------------------------------------------------------- records


class Table:
    """Columns of one CSV as numpy arrays (int64 for counters and timestamps, float otherwise)."""

    def __init__(self, path, header, rows):
        self.path = path
        self.header = header
        self.cols = {}
        for j, name in enumerate(header):
            is_int = name in INT_COLUMNS or name.startswith("sign") or name.startswith("level")
            self.cols[name] = np.array([r[j] for r in rows], dtype=np.int64 if is_int else float)
        self.n = len(rows)

    def __len__(self):
        return self.n

    def has(self, name):
        return name in self.cols

    def get(self, name):
        """Column `name`, or an empty float array if the file does not have it."""
        return self.cols.get(name, np.zeros(0))

    def indexed(self, prefix):
        """Names prefix1, prefix2, ... present in the header, in index order."""
        out = []
        for name in self.header:
            rest = name[len(prefix):]
            if name.startswith(prefix) and rest.isdigit():
                out.append((int(rest), name))
        return [name for _, name in sorted(out)]


def _parse(name, text):
    if name in INT_COLUMNS or name.startswith("sign") or name.startswith("level"):
        return int(text)
    return float(text)  # accepts nan / inf


def read_csv(path):
    """Reads a records CSV. An empty file or a header alone give a table with no rows; malformed
    rows are skipped with a warning; a last line without its newline (cut off when a run was
    killed) is ignored."""
    with open(path, newline="") as f:
        text = f.read()
    # A killed recorder may leave a last line without its newline: a partial row, ignored.
    text = text[:text.rfind("\n") + 1]
    lines = list(csv.reader(text.splitlines()))
    if not lines:
        return Table(path, [], [])
    header = [h.strip() for h in lines[0]]
    rows, bad = [], 0
    for line in lines[1:]:
        if not line:
            continue
        if len(line) != len(header):
            bad += 1
            continue
        try:
            rows.append([_parse(h, v) for h, v in zip(header, line)])
        except ValueError:
            bad += 1
    if bad:
        warn(f"{path}: skipped {bad} malformed row(s)")
    return Table(path, header, rows)


def load_yaml(path):
    try:
        import yaml
    except ImportError as e:  # Debian: python3-yaml
        raise RecordsError(f"cannot read {path}: python3-yaml is not installed ({e})")
    with open(path) as f:
        return yaml.safe_load(f) or {}


class Loop:
    def __init__(self, run, name, config, summary):
        self.run = run
        self.name = name
        self.config = config or {}
        self.summary = summary or {}
        d = os.path.join(run.dir, name)
        self.tables = {}
        for sig in REQUIRED_CSV + OPTIONAL_CSV:
            p = os.path.join(d, sig + ".csv")
            self.tables[sig] = read_csv(p) if os.path.isfile(p) else Table(p, [], [])
        ctl = self.config.get("controller", {}) or {}
        plant = self.config.get("plant", {}) or {}
        self.setpoint = float(ctl.get("setpoint", 0.0) or 0.0)
        self.c = [float(v) for v in (ctl.get("c") or [])]
        self.L_theta = ctl.get("L_theta")
        self.theta = [float(v) for v in (plant.get("theta") or [])]
        self.model = plant.get("model", "")
        st = self.tables["state"]
        xs = st.indexed("x")
        self.n = len(xs) if xs else len(self.c)

    # convenience accessors
    def t(self, sig="state"):
        return self.tables[sig].get("t")

    def x(self, i):
        """x_{i+1}(t) of the true state (0-based i), empty if not recorded."""
        return self.tables["state"].get(f"x{i + 1}")

    def label(self, i):
        """Axis label of x_{i+1} with units when the model has them."""
        if self.model == "qbot":
            return ["x [m]", "v [m/s]"][i] if i < 2 else f"x{i + 1}"
        return f"$x_{{{i + 1}}}$"

    def z_norm(self):
        """||z(t)|| of the true state from the z1..zn columns of state.csv (written in C++ with the
        controller's own law: ncs-sim, the recorder, the plant's own records). None for records
        without them (written before the columns existed)."""
        st = self.tables["state"]
        zs = st.indexed("z")
        if zs and len(st):
            return np.linalg.norm(np.column_stack([st.get(c) for c in zs]), axis=1)
        if len(st):
            warn(f"{self.run.dir}/{self.name}: state.csv has no z1..z{self.n} columns: no ||z|| figure")
        return None

    def zq_norm(self):
        tel = self.tables["telemetry"]
        cols = tel.indexed("zq")
        if not cols or not len(tel):
            return None
        return np.linalg.norm(np.column_stack([tel.get(c) for c in cols]), axis=1)

    def bound(self):
        th = self.summary.get("theorem1") or {}
        b = th.get("bound")
        return (None if b is None else float(b)), th.get("condition_49_holds"), th.get("margin")

    def latency_us(self):
        """Sensor-to-actuator latency of every applied input: input.send_ns - sensor_ns, real-time runs only."""
        inp = self.tables["input"]
        s, e = inp.get("sensor_ns"), inp.get("send_ns")
        if not len(s) or not len(e):
            return np.zeros(0)
        ok = (s > 0) & (e > s)
        return (e[ok] - s[ok]).astype(float) * 1e-3

    def quantized_uplink(self):
        m, mq = self.tables["measurement"], self.tables["measurement_q"]
        return _differs(m, "y", mq, "xq")

    def downlink_kind(self):
        return str(((self.config.get("downlink") or {}).get("quantizer") or {}).get("kind", "none"))

    def input_differs(self):
        """True when the applied u differs from the controller's v (quantizer, delay, hold or saturation)."""
        cmd, inp = self.tables["command"], self.tables["input"]
        v, u = cmd.get("v"), inp.get("u")
        m = min(len(v), len(u))
        return m > 0 and bool(np.any(np.abs(u[:m] - v[:m]) > 1e-12 * (1 + np.abs(v[:m]))))


def _differs(a, pa, b, pb):
    ca, cb = a.indexed(pa), b.indexed(pb)
    m = min(len(a), len(b))
    if not ca or not cb or m == 0:
        return False
    for x, y in zip(ca, cb):
        if np.any(np.abs(a.get(x)[:m] - b.get(y)[:m]) > 1e-12 * (1 + np.abs(a.get(x)[:m]))):
            return True
    return False


def variant_sets(directory):
    """The overrides a variant of `ncs compare` ran its scenario with (<run>/variant.json), [] without."""
    try:
        with open(os.path.join(directory, "variant.json")) as f:
            sets = (json.load(f) or {}).get("sets") or []
    except (OSError, ValueError, AttributeError):
        return []
    return [str(s) for s in sets] if isinstance(sets, list) else []


def scenario_as_run(run):
    """The scenario's name and the overrides of the run: "section5-case2 with `--set P=V --set ...`"."""
    name = run.scenario_name or "?"
    return name + (" with `" + " ".join(f"--set {s}" for s in run.sets) + "`" if run.sets else "")


class Run:
    def __init__(self, directory, name=None):
        self.dir = directory.rstrip("/") or "/"
        self.name = name or os.path.basename(os.path.abspath(self.dir))
        if not os.path.isdir(self.dir):
            raise RecordsError(f"{self.dir}: no such run folder (expected summary.json, scenario.resolved.yaml "
                               f"and <loop>/{{{','.join(REQUIRED_CSV)}}}.csv)")
        missing = []
        sp, yp = os.path.join(self.dir, "summary.json"), os.path.join(self.dir, "scenario.resolved.yaml")
        for p in (sp, yp):
            if not os.path.isfile(p):
                missing.append(p)
        self.summary = {}
        if os.path.isfile(sp):
            try:
                with open(sp) as f:
                    self.summary = json.load(f) or {}
            except ValueError as e:
                raise RecordsError(f"{sp}: not valid JSON ({e})")
        self.scenario = load_yaml(yp) if os.path.isfile(yp) else {}
        configs = {l.get("name"): l for l in (self.scenario.get("loops") or []) if isinstance(l, dict)}
        summaries = {l.get("name"): l for l in (self.summary.get("loops") or []) if isinstance(l, dict)}
        names = list(configs) or list(summaries)
        if not names:  # neither file tells: take the folders that hold records
            names = sorted(d for d in os.listdir(self.dir) if os.path.isfile(os.path.join(self.dir, d, "state.csv")))
        if not names and not missing:
            missing.append(os.path.join(self.dir, "<loop>", "state.csv")
                           + " (no loop in summary.json or scenario.resolved.yaml)")
        for n in names:
            for sig in REQUIRED_CSV:
                p = os.path.join(self.dir, n, sig + ".csv")
                if not os.path.isfile(p):
                    missing.append(p)
        if missing and ((self.scenario.get("recording") or {}).get("format") == "mcap"):
            raise RecordsError(f"{self.dir}: no figures: recording.format: mcap writes no CSV files (the samples "
                               f"are in run.mcap, docs/RECORDING.md; the figures need format csv or both)")
        if missing:
            raise RecordsError(f"{self.dir}: missing records: " + ", ".join(missing))
        self.transient = self.summary.get("transient")
        if self.transient is None:
            self.transient = (self.scenario.get("recording") or {}).get("transient", 0.0)
        self.transient = float(self.transient or 0.0)
        self.scenario_name = self.summary.get("scenario") or self.scenario.get("name") or ""
        self.sets = variant_sets(self.dir)
        self.mode = self.summary.get("mode", "")
        self.loops = [Loop(self, n, configs.get(n), summaries.get(n)) for n in names]


# --------------------------------------------------------------------------- maths


def fmt(v):
    """Number format of compare.md: 6 significant digits, n/a for null."""
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    v = float(v)
    return "n/a" if math.isnan(v) else f"{v:.6g}"


# --------------------------------------------------------------------------- figure helpers


def style(i):
    return dict(color=COLORS[i % len(COLORS)], linestyle=STYLES[i % len(STYLES)])


def no_data(ax, what="no samples recorded"):
    ax.text(0.5, 0.5, what, transform=ax.transAxes, ha="center", va="center", color="0.4", fontsize=11)


# Drawing and saving take nine tenths of the time: each figure is drawn in a forked child while
# the next is built, as many at once as there are cores (NCS_PLOT_JOBS=1: one after the other).
JOBS = max(1, int(os.environ.get("NCS_PLOT_JOBS", os.cpu_count() or 1)))
_drawing = []  # (pid, the figure's first file) of the children still drawing


def _save(fig, paths):
    fig.tight_layout()
    for p in paths:
        fig.savefig(p, dpi=150 if p.endswith(".png") else None)


def wait_figures(at_most=0):
    """Waits until at most `at_most` figures are still being drawn; an error if one failed."""
    while len(_drawing) > at_most:
        pid, path = _drawing.pop(0)
        _, status = os.waitpid(pid, 0)
        if os.waitstatus_to_exitcode(status) != 0:
            raise OSError(f"drawing {path} failed (exit status {os.waitstatus_to_exitcode(status)})")


def finish(fig, ax_list, path_noext, written):
    for ax in ax_list:
        ax.grid(True, alpha=0.3)
        handles, labels = ax.get_legend_handles_labels()
        if handles:
            ax.legend(loc="best", fontsize=8, framealpha=0.85)
    paths = [f"{path_noext}.{ext}" for ext in ("png", "svg")]
    written.extend(paths)
    if JOBS > 1:
        wait_figures(JOBS - 1)
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            code = 1
            try:
                _save(fig, paths)
                code = 0
            except BaseException:
                import traceback
                traceback.print_exc()
            finally:
                sys.stderr.flush()
                os._exit(code)
        _drawing.append((pid, paths[0]))
    else:
        _save(fig, paths)
    plt.close(fig)


def run_title(loop):
    r = loop.run
    multi = len(r.loops) > 1
    name = f"{r.scenario_name} [{r.name}]" if r.scenario_name and r.scenario_name != r.name else r.name
    return name + (f", loop {loop.name}" if multi else "")


def plot_bound(ax, loop, color, tag=""):
    """Horizontal Theorem 1 bound from the end of the transient, or a note why there is none."""
    b, holds, margin = loop.bound()
    t = loop.t()
    if b is not None and len(t) and float(t[-1]) >= loop.run.transient:
        ax.hlines(b, loop.run.transient, float(t[-1]), colors=color, linestyles=":", linewidth=2.0,
                  label=f"{tag}Theorem 1 bound $\\sqrt{{M/\\epsilon}}$ = {b:.4g}" + ("" if holds else " ((49) fails)"))
        return None
    if b is None:
        m = "" if margin is None else f", margin {margin:.3g}"
        return f"{tag}no Theorem 1 bound: condition (49) {'fails' if holds is False else 'not evaluated'}{m}"
    return None


# --------------------------------------------------------------------------- one run


def plot_run(run):
    out = os.path.join(run.dir, "figures")
    os.makedirs(out, exist_ok=True)
    written = []
    for loop in run.loops:
        base = os.path.join(out, loop.name)
        title = run_title(loop)
        t = loop.t()
        mq = loop.tables["measurement_q"]
        up_q = loop.quantized_uplink()

        # x(t) and v(t)
        for i, (fig_no, sym) in enumerate(((3, "x"), (4, "v"))):
            if i > 0 and i >= loop.n:
                break  # n = 1: no second state
            fig, ax = plt.subplots(figsize=(8, 4.5))
            xi = loop.x(i)
            name = sym if loop.model == "qbot" else f"x_{i + 1}"
            if len(xi):
                ax.plot(t, xi, color="tab:blue", linewidth=1.6, label=f"${name}(t)$ (plant state)")
                if up_q and mq.has(f"xq{i + 1}") and len(mq):
                    ax.step(mq.get("t"), mq.get(f"xq{i + 1}"), where="post", color="tab:orange", linewidth=0.9,
                            alpha=0.8, label=f"$q({name})$ received by the controller")
            else:
                no_data(ax)
            if i == 0:
                ax.axhline(loop.setpoint, color="k", linestyle="--", linewidth=1.0,
                           label=f"set point $x_s$ = {loop.setpoint:g}")
            ax.set_xlabel("t [s]")
            ax.set_ylabel(loop.label(i))
            ax.set_title(f"{sym}(t) - {title} (cf. Fig. {fig_no})")
            finish(fig, [ax], f"{base}_{sym}", written)

        # all states for n > 2
        if loop.n > 2:
            fig, ax = plt.subplots(figsize=(8, 4.5))
            if len(t):
                for i in range(loop.n):
                    ax.plot(t, loop.x(i), label=f"$x_{{{i + 1}}}(t)$", **style(i))
            else:
                no_data(ax)
            ax.axhline(loop.setpoint, color="k", linestyle="--", linewidth=0.8, label="set point $x_s$")
            ax.set_xlabel("t [s]")
            ax.set_ylabel("state")
            ax.set_title(f"states x(t) - {title}")
            finish(fig, [ax], f"{base}_states", written)

        # u(t): controller output v, applied u = Q2(v)
        fig, ax = plt.subplots(figsize=(8, 4.5))
        plot_u_panel(ax, loop, both=True)
        ax.set_title(f"u(t) - {title} (cf. Fig. 5)")
        finish(fig, [ax], f"{base}_u", written)

        # theta_hat(t)
        fig, ax = plt.subplots(figsize=(8, 4.5))
        plot_theta(ax, [loop], single=True)
        ax.set_title(f"parameter estimate $\\hat\\theta(t)$ - {title}")
        finish(fig, [ax], f"{base}_theta_hat", written)

        # ||z(t)|| against the Theorem 1 bound
        fig, ax = plt.subplots(figsize=(8, 4.5))
        plot_z(ax, [loop], single=True)
        ax.set_title(f"error norm $\\Vert z(t)\\Vert$ against Theorem 1 - {title}")
        finish(fig, [ax], f"{base}_z", written)

        # latency histogram (real-time runs)
        lat = loop.latency_us()
        if len(lat):
            fig, ax = plt.subplots(figsize=(8, 4.5))
            plot_latency(ax, [loop])
            ax.set_title(f"sensor-to-actuator latency (input.send_ns - sensor_ns) - {title}")
            finish(fig, [ax], f"{base}_latency", written)
    plot_media_run(run, out, written)
    return written


def plot_u_panel(ax, loop, both):
    """v(t) (the controller's unquantized output) as a line and u(t) applied by the actuator as a step
    plot (u = Q2(v) when the downlink quantizes). When u equals v (no quantizer, no delay) only u(t) is
    drawn unless `both`. Returns the panel's description for a title."""
    cmd, inp = loop.tables["command"], loop.tables["input"]
    q_cfg = loop.downlink_kind() != "none"
    differs = loop.input_differs()
    drew = False
    if len(cmd) and (both or q_cfg or differs):
        ax.plot(cmd.get("t"), cmd.get("v"), color="tab:blue", linewidth=1.4,
                label="$v(t)$: control designed from $x^q$ (unquantized)")
        drew = True
    if len(inp):
        if q_cfg:
            ulabel = "$u(t) = q(v(t))$: quantized input, applied"
        elif differs:
            ulabel = "$u(t)$ applied (v after the downlink: delayed / held)"
        else:
            ulabel = "$u(t)$ applied (no input quantization)"
        if both or q_cfg or differs:
            ax.step(inp.get("t"), inp.get("u"), where="post", color="tab:red", linewidth=1.0, label=ulabel)
        else:
            ax.plot(inp.get("t"), inp.get("u"), color="tab:blue", linewidth=1.4, label=ulabel)
        ur = inp.get("u_requested")
        if len(ur) and np.any(np.abs(ur - inp.get("u")) > 1e-12 * (1 + np.abs(ur))):
            ax.step(inp.get("t"), ur, where="post", color="tab:green", linestyle="--", linewidth=0.9,
                    label="$u$ requested (before actuator limits)")
        drew = True
    if not drew:
        no_data(ax)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("u")
    if q_cfg:
        return "$v(t)$ and $u(t) = q(v(t))$"
    return "$v(t)$ and applied $u(t)$" if differs else "$u(t)$"


def plot_theta(ax, loops, single=False):
    drew, true_drawn = False, set()
    for j, loop in enumerate(loops):
        tel = loop.tables["telemetry"]
        cols = tel.indexed("theta_hat")
        if not len(tel) and not single:
            ax.plot([], [], label=f"{loop.run.name} (no samples)", **style(j))
        for m, col in enumerate(cols):
            if not len(tel):
                continue
            s = style(j if not single else m)
            who = "" if single else f"{loop.run.name}: "
            ax.plot(tel.get("t"), tel.get(col), linewidth=1.5, label=f"{who}$\\hat\\theta_{{{m + 1}}}(t)$", **s)
            drew = True
        for m, th in enumerate(loop.theta):
            if (m, th) in true_drawn:
                continue
            true_drawn.add((m, th))
            ax.axhline(th, color="0.3", linestyle="--", linewidth=1.0,
                       label=f"true $\\theta_{{{m + 1}}}$ = {th:g} (unknown to the controller)")
        if loop.L_theta is not None and ("L", loop.L_theta) not in true_drawn and len(tel):
            true_drawn.add(("L", loop.L_theta))
            L = float(loop.L_theta)
            ax.axhline(L, color="0.6", linestyle=":", linewidth=1.0,
                       label=f"projection radius $\\pm L_\\theta$ = {L:g}")
            ax.axhline(-L, color="0.6", linestyle=":", linewidth=1.0)
    if not drew:
        no_data(ax, "no samples recorded" if any(l.tables["telemetry"].indexed("theta_hat") for l in loops) or
                not any(len(l.tables["telemetry"]) for l in loops) else "no unknown parameters (r = 0)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("$\\hat\\theta$")


def plot_z(ax, loops, single=False):
    notes, drew = [], False
    for j, loop in enumerate(loops):
        s = style(j)
        who = "" if single else f"{loop.run.name}: "
        z = loop.z_norm()
        t = loop.t()
        if z is not None and not len(z) and not single:
            ax.plot([], [], label=f"{loop.run.name} (no samples)", **s)
        if z is not None and len(z):
            ax.plot(t, z, linewidth=1.5, label=f"{who}$\\Vert z(t)\\Vert$ from the true state", **s)
            drew = True
            after = t >= loop.run.transient
            if np.any(after):
                k = int(np.argmax(np.where(after, z, -np.inf)))
                ax.plot([t[k]], [z[k]], marker="o", color=s["color"], markersize=5, linestyle="none",
                        label=f"{who}max after transient = {z[k]:.4g}")
        if single:
            zq = loop.zq_norm()
            if zq is not None and loop.quantized_uplink():
                ax.plot(loop.t("telemetry"), zq, color="tab:orange", linewidth=0.8, alpha=0.7,
                        label="$\\Vert z^q(t)\\Vert$ seen by the controller")
        note = plot_bound(ax, loop, "k" if single else s["color"], who)
        if note:
            notes.append(note)
    if not drew:
        no_data(ax)
    tr = loops[0].run.transient if loops else 0.0
    if tr > 0 and drew:
        ax.axvline(tr, color="0.5", linestyle="--", linewidth=0.8, label=f"end of transient t = {tr:g} s")
    if notes:
        ax.text(0.98, 0.5, "\n".join(notes), transform=ax.transAxes, ha="right", va="center", fontsize=8,
                bbox=dict(boxstyle="round", facecolor="white", edgecolor="0.7", alpha=0.9))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("$\\Vert z\\Vert$")
    top = ax.get_ylim()[1]
    ax.set_ylim(bottom=-0.02 * top)  # a bound of 0 (no quantization) stays visible


def plot_latency(ax, loops):
    drew = False
    for j, loop in enumerate(loops):
        lat = loop.latency_us()
        if not len(lat):
            continue
        s = style(j)
        who = f"{loop.run.name}: " if len(loops) > 1 else ""
        p50, p99 = np.percentile(lat, 50), np.percentile(lat, 99)
        ax.hist(lat, bins=min(60, max(10, len(lat) // 20)), color=s["color"], alpha=0.5 if len(loops) > 1 else 0.8,
                label=f"{who}{len(lat)} samples")
        lc = "k" if len(loops) == 1 else s["color"]
        ax.axvline(p50, color=lc, linestyle="--", linewidth=1.0, label=f"{who}p50 = {p50:.1f} µs")
        ax.axvline(p99, color=lc, linestyle=":", linewidth=1.2, label=f"{who}p99 = {p99:.1f} µs")
        drew = True
    if not drew:
        no_data(ax, "no real-time latency samples")
    ax.set_xlabel("latency [µs]")
    ax.set_ylabel("samples")



# --------------------------------------------------------------------------- shared media


def read_media(run_dir):
    """{medium: {"channel": [...], "k": [...], "offer": [...], "start": [...], "fate": [...]}} from
    <run>/media/<name>.csv (docs/NETWORKS.md); {} when the run had no shared medium."""
    out = {}
    d = os.path.join(run_dir, "media")
    if not os.path.isdir(d):
        return out
    for fn in sorted(os.listdir(d)):
        if not fn.endswith(".csv"):
            continue
        with open(os.path.join(d, fn), newline="") as f:
            text = f.read()
        text = text[:text.rfind("\n") + 1]
        rows = list(csv.reader(text.splitlines()))
        if not rows:
            continue
        head = rows[0]
        cols = {h: [] for h in head}
        for r in rows[1:]:
            if len(r) != len(head):
                continue
            for h, v in zip(head, r):
                cols[h].append(v)
        for h in ("offer", "start", "finish"):
            cols[h] = [float(v) for v in cols.get(h, [])]
        out[fn[:-4]] = cols
    return out


def media_entry(run, name):
    for m in run.summary.get("media") or []:
        if m.get("name") == name:
            return m
    return {}


def plot_media_delay(ax, run, name, cols, j):
    """Queueing delay (start - offer) of each delivered frame against its offer time, in ms."""
    t = [o for o, fate in zip(cols["offer"], cols["fate"]) if fate == "delivered"]
    d = [1e3 * (s - o) for o, s, fate in zip(cols["offer"], cols["start"], cols["fate"]) if fate == "delivered"]
    m = media_entry(run, name)
    util, drops = m.get("utilization"), m.get("drops")
    label = f"{run.name}: utilization {fmt(util)}, drops {fmt(drops)}"
    st = style(j)
    ax.plot(t, d, linestyle="none", marker=".", markersize=2, color=st.get("color"), label=label)


def plot_media_compare(runs, out, written):
    media = {r.name: read_media(r.dir) for r in runs}
    names = []
    for r in runs:
        for n in media[r.name]:
            if n not in names:
                names.append(n)
    for name in names:
        with_medium = [r for r in runs if name in media[r.name]]
        # queueing delay, one panel per run (their scales differ by orders of magnitude)
        k = len(with_medium)
        fig, axes = plt.subplots(k, 1, figsize=(8, 2.6 * k + 0.6), sharex=True, squeeze=False)
        axes = axes[:, 0]
        for j, (ax, r) in enumerate(zip(axes, with_medium)):
            plot_media_delay(ax, r, name, media[r.name][name], j)
            ax.set_ylabel("queueing delay [ms]")
            ax.set_title(f"({chr(ord('a') + j)}) {r.name}", fontsize=9)
        axes[-1].set_xlabel("offer time t [s]")
        fig.suptitle(f"Queueing delay on medium '{name}' (start - offer of each delivered frame)", fontsize=11)
        finish(fig, list(axes), os.path.join(out, f"fig_media_delay_{name}"), written)
        # x(t) of every loop on the medium, one panel per run
        k = len(with_medium)
        fig, axes = plt.subplots(k, 1, figsize=(8, 3.0 * k + 0.6), sharex=True, squeeze=False)
        axes = axes[:, 0]
        for j, (ax, r) in enumerate(zip(axes, with_medium)):
            loops = [l.split(".")[0] for l in dict.fromkeys(media[r.name][name]["channel"])]
            drew = False
            for i, loop in enumerate(r.loops):
                if loop.name not in loops and loops:
                    continue
                x = loop.x(0)
                if len(x):
                    ax.plot(loop.t(), x, linewidth=1.0, label=loop.name,
                            color=plt.cm.viridis(i / max(1, len(r.loops) - 1)))
                    drew = True
            if not drew:
                no_data(ax)
            for sp in sorted({l.setpoint for l in r.loops}):
                ax.axhline(sp, color="k", linestyle=":", linewidth=1.0)
            m = media_entry(r, name)
            qd = m.get("queue_delay_p99")
            qd = fmt(1e3 * qd) if isinstance(qd, (int, float)) else "n/a"
            ax.set_title(f"({chr(ord('a') + j)}) {r.name}: utilization {fmt(m.get('utilization'))}, "
                         f"drops {fmt(m.get('drops'))}, queueing delay p99 {qd} ms", fontsize=9)
            ax.set_ylabel(r.loops[0].label(0) if r.loops else "x")
            if len(r.loops) <= 12:
                ax.legend(fontsize=6, ncol=6, loc="lower right")
        axes[-1].set_xlabel("t [s]")
        fig.suptitle(f"x(t) of every loop on medium '{name}'", fontsize=11)
        finish(fig, list(axes), os.path.join(out, f"fig_media_x_{name}"), written)


def media_markdown(runs):
    rows = []
    for r in runs:
        for m in r.summary.get("media") or []:
            rows.append("| " + " | ".join([r.name, m.get("name", ""), m.get("mac", ""), fmt(m.get("utilization")),
                                           fmt(m.get("carried")), fmt(m.get("frames")), fmt(m.get("drops")),
                                           fmt(m.get("queue_delay_p50")), fmt(m.get("queue_delay_p99")),
                                           fmt(m.get("queue_delay_max"))]) + " |")
    if not rows:
        return []
    return ["", "## Shared media", "",
            "Utilization: offered frame time over the run time (above 1: more than the medium carries); carried: "
            "the frame time of delivered frames; queueing delay in s (start - offer of delivered frames).", "",
            "| run | medium | mac | utilization | carried | frames | drops | queue delay p50 | p99 | max |",
            "|---|---|---|---:|---:|---:|---:|---:|---:|---:|"] + rows


def plot_sweep(path, out):
    """fig_sweep_final_error: per variant the worst and the mean final error over the loops against the
    number of loops sharing the medium, and the medium's utilization on a second panel."""
    with open(path) as f:
        rows = json.load(f)
    os.makedirs(out, exist_ok=True)
    written = []
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    fig, (ax, au) = plt.subplots(2, 1, figsize=(8, 7), sharex=True, gridspec_kw={"height_ratios": [3, 2]})
    for j, v in enumerate(variants):
        rs = sorted((r for r in rows if r["variant"] == v), key=lambda r: r["loops"])
        n = [r["loops"] for r in rs]
        st = style(j)
        ax.semilogy(n, [max(r["final_error_max"], 1e-12) for r in rs], marker="o", color=st["color"],
                    label=f"{v}: worst loop")
        ax.semilogy(n, [max(r["final_error_mean"], 1e-12) for r in rs], marker=".", linestyle=":", color=st["color"],
                    label=f"{v}: mean over loops")
        au.plot(n, [r["utilization"] if r["utilization"] is not None else float("nan") for r in rs], marker="o",
                color=st["color"], label=v)
    au.axhline(1.0, color="k", linestyle=":", linewidth=1.0, label="capacity")
    ax.set_ylabel("final error |x1(T) - x_s|")
    ax.set_title("Final error against the number of loops sharing the medium", fontsize=10)
    au.set_xlabel("loops on the medium")
    au.set_ylabel("utilization (offered)")
    ax.legend(fontsize=7)
    au.legend(fontsize=7)
    finish(fig, [ax, au], os.path.join(out, "fig_sweep_final_error"), written)
    return written


def plot_media_run(run, out, written):
    for name, cols in read_media(run.dir).items():
        fig, ax = plt.subplots(figsize=(8, 4.5))
        plot_media_delay(ax, run, name, cols, 0)
        ax.set_xlabel("offer time t [s]")
        ax.set_ylabel("queueing delay [ms]")
        ax.set_title(f"Queueing delay on medium '{name}'", fontsize=10)
        finish(fig, [ax], os.path.join(out, f"media_{name}_delay"), written)


# --------------------------------------------------------------------------- compare


def loop_groups(runs):
    """[(loop name or None, [Loop of each run])]: one group when every run has one loop (names may
    differ), else one group per loop name (runs lacking it are left out of that group)."""
    if all(len(r.loops) == 1 for r in runs):
        return [(None, [r.loops[0] for r in runs])]
    names = []
    for r in runs:
        for l in r.loops:
            if l.name not in names:
                names.append(l.name)
    return [(n, [l for r in runs for l in r.loops if l.name == n]) for n in names]


def plot_compare(runs, out):
    os.makedirs(out, exist_ok=True)
    written = []
    names = " vs ".join(r.name for r in runs)
    for lname, loops in loop_groups(runs):
        sfx = f"_{lname}" if lname else ""
        ltag = f", loop {lname}" if lname else ""
        ref = loops[0]
        qb = ref.model == "qbot"

        # Fig. 3 x(t), Fig. 4 v(t)
        for i, (fig_no, sym, what) in enumerate(((3, "x", "position"), (4, "v", "velocity"))):
            fig, ax = plt.subplots(figsize=(8, 4.5))
            drew = False
            for j, loop in enumerate(loops):
                xi = loop.x(i)
                if len(xi):
                    ax.plot(loop.t(), xi, linewidth=1.6, label=f"{loop.run.name}", **style(j))
                    drew = True
                else:
                    ax.plot([], [], label=f"{loop.run.name} (no samples)", **style(j))
            if not drew:
                no_data(ax)
            if i == 0:
                sps = sorted({l.setpoint for l in loops})
                for sp in sps:
                    ax.axhline(sp, color="k", linestyle=":", linewidth=1.0, label=f"set point $x_s$ = {sp:g}")
            ax.set_xlabel("t [s]")
            ax.set_ylabel(ref.label(i))
            sname = sym if qb else f"x{i + 1}"
            ax.set_title(f"Fig. {fig_no}. Comparison of {sname}(t){'' if not qb else ' (' + what + ')'}: {names}{ltag}",
                         fontsize=10)
            finish(fig, [ax], os.path.join(out, f"fig{fig_no}_{sym}{sfx}"), written)

        # Fig. 5 u(t): one panel per run
        k = len(loops)
        fig, axes = plt.subplots(k, 1, figsize=(8, 3.2 * k + 0.6), sharex=True, squeeze=False)
        axes = axes[:, 0]
        for j, (ax, loop) in enumerate(zip(axes, loops)):
            what = plot_u_panel(ax, loop, both=False)
            letter = chr(ord("a") + j) if j < 26 else str(j + 1)
            ax.set_title(f"({letter}) {what} in {loop.run.name}", fontsize=10)
            if j < k - 1:
                ax.set_xlabel("")
        fig.suptitle(f"Fig. 5. Comparison of u(t): {names}{ltag}", fontsize=11)
        finish(fig, list(axes), os.path.join(out, f"fig5_u{sfx}"), written)

        # theta_hat and ||z|| overlays
        fig, ax = plt.subplots(figsize=(8, 4.5))
        plot_theta(ax, loops)
        ax.set_title(f"Parameter estimate $\\hat\\theta(t)$: {names}{ltag}", fontsize=10)
        finish(fig, [ax], os.path.join(out, f"fig_theta_hat{sfx}"), written)

        fig, ax = plt.subplots(figsize=(8, 4.5))
        plot_z(ax, loops)
        ax.set_title(f"Error norm $\\Vert z(t)\\Vert$ against Theorem 1: {names}{ltag}", fontsize=10)
        finish(fig, [ax], os.path.join(out, f"fig_z{sfx}"), written)

        if any(len(l.latency_us()) for l in loops):
            fig, ax = plt.subplots(figsize=(8, 4.5))
            plot_latency(ax, loops)
            ax.set_title(f"Sensor-to-actuator latency: {names}{ltag}", fontsize=10)
            finish(fig, [ax], os.path.join(out, f"fig_latency{sfx}"), written)

    plot_media_compare(runs, out, written)
    md = os.path.join(out, "compare.md")
    with open(md, "w") as f:
        f.write(compare_markdown(runs, out, written))
    written.append(md)
    return written


TABLE_COLUMNS = ["run", "loop", "samples", "final error", "overshoot", "max ‖z‖ after transient",
                 "Theorem 1 bound", "(49) holds", "uplink bits ratio", "downlink bits ratio",
                 "uplink transmissions", "downlink transmissions"]


def table_row(run, s):
    th = s.get("theorem1") or {}
    up, dn = s.get("uplink") or {}, s.get("downlink") or {}
    return [run.name, s.get("name", ""), fmt(s.get("samples")), fmt(s.get("final_error")), fmt(s.get("overshoot")),
            fmt(s.get("max_z_after_transient")), fmt(th.get("bound")), fmt(th.get("condition_49_holds")),
            fmt(up.get("bits_ratio")), fmt(dn.get("bits_ratio")), fmt(up.get("transmissions")),
            fmt(dn.get("transmissions"))]


def compare_markdown(runs, out, written):
    lines = ["# Run comparison", "",
             "Figures per run and loop from each run's `summary.json` (final error ‖x_1(T) - x_s‖ as an absolute "
             "value, overshoot relative to the distance from x_1(0) to x_s, max ‖z‖ after the transient against the "
             "Theorem 1 bound sqrt(M/epsilon), bits sent over raw bits and transmissions per channel). n/a: null in "
             "summary.json.",
             "", "| " + " | ".join(TABLE_COLUMNS) + " |",
             "|" + "|".join(["---"] * 2 + ["---:"] * (len(TABLE_COLUMNS) - 2)) + "|"]
    for r in runs:
        entries = r.summary.get("loops") or []
        if not entries:
            lines.append("| " + " | ".join([r.name, "-"] + ["n/a"] * (len(TABLE_COLUMNS) - 2)) + " |")
        for s in entries:
            lines.append("| " + " | ".join(table_row(r, s)) + " |")
    lines += media_markdown(runs)
    lines += ["", "## Runs", ""]
    for r in runs:
        lines.append(f"- **{r.name}**: `{os.path.abspath(r.dir)}` (scenario {scenario_as_run(r)}, "
                     f"mode {r.mode or '?'}, transient {r.transient:g} s)")
    lines += ["", "## Figures", ""]
    for p in written:
        if p.endswith(".png"):
            rel = os.path.relpath(p, out)
            lines.append(f"![{rel}]({rel})")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- main


def parse_pair(s):
    if "=" in s:
        name, d = s.split("=", 1)
        if name and d:
            return name, d
    return None, s


def main(argv=None):
    ap = argparse.ArgumentParser(prog=PROG, description="Figures of NCS emulator runs (paper Section V, Figs. 3-5).")
    ap.add_argument("--compare", action="store_true", help="overlay several runs: NAME=DIR ...")
    ap.add_argument("--out", help="output folder of --compare")
    ap.add_argument("--sweep", metavar="SWEEP_JSON", help="final error against the number of loops (ncs media-sweep)")
    ap.add_argument("runs", nargs="*", metavar="DIR | NAME=DIR")
    a = ap.parse_args(argv)
    try:
        if a.sweep:
            written = plot_sweep(a.sweep, a.out or os.path.dirname(a.sweep))
            wait_figures()
            print(f"{PROG}: {len(written)} files in {a.out or os.path.dirname(a.sweep)}")
        elif not a.runs:
            ap.error("a run folder expected")
        elif a.compare:
            if not a.out:
                ap.error("--compare needs --out OUT")
            pairs = [parse_pair(s) for s in a.runs]
            runs = [Run(d, n) for n, d in pairs]
            written = plot_compare(runs, a.out)
            wait_figures()
            print(f"{PROG}: {len(written)} files in {a.out}")
        else:
            if len(a.runs) != 1:
                ap.error("one run folder expected (use --compare --out OUT NAME=DIR ... for several)")
            run = Run(a.runs[0])
            written = plot_run(run)
            wait_figures()
            print(f"{PROG}: {len(written)} figures in {os.path.join(run.dir, 'figures')}")
    except RecordsError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
