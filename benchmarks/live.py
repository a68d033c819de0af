"""`seatforce live` in real time (python benchmarks/run.py --only live).

Recordings: 40 s at 60 and 120 fps, 640 x 480, frames that look like a USB
camera's (a textured room behind the chair, sensor noise of 4 grey levels,
MJPG at JPEG quality 90: 65-80 KB a frame), rendered once and cached; their
CAN log played by a separate process on udp_multicast inside a private
network namespace, the operator's page open in headless Chromium, the
forces published on a second udp_multicast bus (CAN FD) to a receiver
process that decodes them with the shipped DBC.

Printed:

1. where the time goes per stage: decode and track (per frame, the camera
   process), smooth, QP build, QP solve, bands (per window: the same windows
   offline, each stage timed), write, publish, page (per block, the live
   session's own counts), and the CPU each process used;
2. per run: rows with forces, latency p50/p99/max, the whole delay p99,
   nRMSE, the seat bus's frames against live.csv, the thrusts found; quiet,
   beside one CPU-bound process, beside three;
3. lags 0, 2, 4, 6: nRMSE and delay.

Timing figures mean something only on an otherwise quiet machine: the load
average before and after each run is printed with it.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from common import nrmse

LIVE_CACHE = Path(tempfile.gettempdir()) / "seatforce-bench-live"
ROOT = Path(__file__).resolve().parents[1]
HELPERS = ROOT / "tests" / "helpers"
CAN_IN, CAN_OUT = "239.74.163.2", "239.74.163.3"
CHROMIUM = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            "--disable-dev-shm-usage", "--window-size=1300,900"]


def recording(fps: int, duration: float = 40.0, seed: int = 401) -> Path:
    """A camera-like 640 x 480 MJPG recording with its CAN log and truth, rendered once and cached."""
    from seatforce.sim import SimOptions
    from seatforce.sim.raw import RawOptions, write_raw_trial
    d = LIVE_CACHE / f"cam-{duration:g}s-{fps}fps-{seed}"
    if not (d / "truth.csv").is_file():
        print(f"rendering the {duration:g} s, {fps} fps recording once (cached in {d}) ...", flush=True)
        tmp = d.with_name(d.name + ".partial")
        shutil.rmtree(tmp, ignore_errors=True)
        write_raw_trial(SimOptions(kind="long", seed=seed, duration=duration, fps=fps),
                        RawOptions(fps=fps, seed=8, texture=12.0, pixel_noise=4.0, jpeg_quality=90), tmp)
        shutil.rmtree(d, ignore_errors=True)
        tmp.rename(d)
    return d


def _load() -> str:
    return f"{os.getloadavg()[0]:.1f}"


def _cpu_times() -> np.ndarray:
    """/proc/stat's totals (user, nice, system, idle, iowait, irq, softirq, steal), in ticks."""
    return np.array(Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:9], float)


def _steal(t0: np.ndarray, t1: np.ndarray) -> float:
    """Share of the machine's time the hypervisor took from this VM between two _cpu_times (steal)."""
    d = t1 - t0
    return float(d[7] / d.sum()) if d.sum() > 0 else 0.0


def _cpu_s(pid: int) -> float:
    """CPU seconds (user + system) of a process and its threads so far; NaN once gone."""
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def _tree(pid: int) -> dict[int, str]:
    """pid -> name of a process and all its descendants."""
    out, todo = {}, [pid]
    while todo:
        p = todo.pop()
        try:
            out[p] = Path(f"/proc/{p}/comm").read_text().strip()
            kids = Path(f"/proc/{p}/task/{p}/children").read_text().split()
        except OSError:
            continue
        todo += [int(k) for k in kids]
    return out


class _CpuWatch:
    """CPU seconds per process of the session (estimator, camera, page) and of Chromium, sampled while they live."""

    def __init__(self):
        self.first, self.last, self.names = {}, {}, {}

    def sample(self, roots):
        for root, label in roots:
            for pid, name in _tree(root).items():
                c = _cpu_s(pid)
                if np.isfinite(c):
                    self.first.setdefault(pid, c)
                    self.last[pid] = c
                    self.names[pid] = label if pid == root else f"{label}:{name}"

    def shares(self, seconds: float) -> dict[str, float]:
        out: dict[str, float] = {}
        for pid, name in self.names.items():
            key = "chromium" if "chrom" in name else name.split(":")[-1] if ":sf-" in name else name
            out[key] = out.get(key, 0.0) + (self.last[pid] - self.first[pid]) / seconds
        return out


class _realtime:
    """This process at real-time priority for a moment (where permitted): the
    harness hands the session's start to the CAN player without waiting behind
    the load, so that the plate's log and the video start together."""

    def __enter__(self):
        self.saved = None
        try:
            self.saved = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(40))
        except (AttributeError, OSError):
            self.saved = None
        return self

    def __exit__(self, *exc):
        if self.saved is not None:
            os.sched_setscheduler(0, self.saved[0], self.saved[1])
        return False


def _chromium(ex, url, prof):
    exe = shutil.which("chromium")
    if exe is None:
        return None
    return subprocess.Popen(ex + [exe, *CHROMIUM, f"--user-data-dir={prof}", "--remote-debugging-port=0", url],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _burners(n: int):
    """n CPU-bound processes (another user's work on the PC), at the default priority."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def run_live(d: Path, ns: str, *, lag: int | None = None, burn: int = 0, serve: bool = True,
             publish: bool = True, tag: str = "", keep: bool = False, extra=()) -> dict:
    """One real-time session; returns its figures (and prints one line)."""
    from seatforce import QUANTITIES
    ex = ["ip", "netns", "exec", ns]
    truth = np.genfromtxt(d / "truth.csv", delimiter=",", names=True)
    fps = 1.0 / np.median(np.diff(truth["time"]))
    work = Path(tempfile.mkdtemp(prefix="seatforce-live-"))
    out, rep = work / "live.csv", work / "report.json"
    # the player stands in for the force plate's hardware, which never stalls: real-time priority where permitted,
    # so that its delays under load are not counted as the session's
    rt = ["chrt", "--rr", "30"] if shutil.which("chrt") and os.geteuid() == 0 else []
    player = subprocess.Popen(ex + rt + [sys.executable, str(HELPERS / "can_player.py"), str(d / "forceplate.log"),
                                    "udp_multicast", CAN_IN, str(9 / fps)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    player.stdout.readline()
    receiver = None
    if publish:
        # the receiver stands in for the seat controller, a device of its own: real-time priority too
        receiver = subprocess.Popen(ex + rt + [sys.executable, str(HELPERS / "seat_receiver.py"),
                                          str(ROOT / "src" / "seatforce" / "data" / "seatforces.dbc"), "udp_multicast",
                                          CAN_OUT, str(work / "frames.jsonl"), "3.0", "300"],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        receiver.stdout.readline()
    cmd = ex + [sys.executable, "-m", "seatforce", "live", "--config", str(d / "trial.toml"), "--camera",
                str(d / "video.avi"), "--can-interface", "udp_multicast", "--can-channel", CAN_IN, "-o", str(out),
                "--report", str(rep)]
    if lag is not None:
        cmd += ["--lag", str(lag)]
    if serve:
        cmd += ["--serve", "127.0.0.1:8765"]
    if publish:
        cmd += ["--publish-interface", "udp_multicast", "--publish-channel", CAN_OUT]
    cmd += list(extra)
    burners = _burners(burn)
    time.sleep(0.5 if burn else 0.0)
    load0, cpu0 = _load(), _cpu_times()
    live = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    with _realtime():                           # "go" within a millisecond of "ready", whatever the load
        live.stderr.readline()                  # ready: the video starts playing
        player.stdin.write("go\n"); player.stdin.flush()
    t_go = time.perf_counter()
    browser = None
    if serve:
        live.stderr.readline()                  # operator's page: URL
        browser = _chromium(ex, "http://127.0.0.1:8765/", work / "chromium")
    watch = _CpuWatch()
    roots = [(live.pid, "estimator")] + ([(browser.pid, "chromium")] if browser else [])
    while live.poll() is None:
        watch.sample(roots)
        time.sleep(0.5)
    elapsed = time.perf_counter() - t_go
    err = live.stderr.read()
    load1, steal = _load(), _steal(cpu0, _cpu_times())
    for p in burners:
        p.kill(); p.wait()
    player.communicate(timeout=30)
    if browser is not None:
        browser.terminate(); browser.wait(timeout=10)
    frames = []
    if receiver is not None:
        receiver.communicate(timeout=60)
        frames = [json.loads(ln) for ln in (work / "frames.jsonl").read_text().splitlines()]
    cols = np.genfromtxt(out, delimiter=",", names=True)
    report = json.loads(rep.read_text())
    x = np.stack([cols[q] for q in QUANTITIES], 1)
    tr = {k: truth[k] for k in truth.dtype.names}
    e, _ = nrmse(x, tr, truth["time"], cols["time"])
    ok = np.isfinite(x).all(1)
    res = {"tag": tag, "fps": fps, "lag": 6 if lag is None else lag, "burn": burn, "rows": cols.size,
           "forces": float(np.isfinite(cols["F_aN"]).mean()), "lat": cols["latency_s"], "delay": cols["delay_s"],
           "nrmse": e, "nrmse_est": nrmse(x[ok], tr, truth["time"], cols["time"][ok])[0] if ok.any() else np.nan,
           "load": f"{load0} -> {load1}, steal {100 * steal:.1f} %", "report": report, "cpu": watch.shares(elapsed),
           "bus": _bus_check(frames, cols) if publish else None, "err": err,
           "thrusts": _thrust_check(report, truth, d)}
    if keep:
        res["work"] = work
    else:
        shutil.rmtree(work, ignore_errors=True)
    return res


def _bus_check(frames, cols) -> dict:
    """The receiver's SeatForces against live.csv: share of rows with forces that got one, largest error in steps."""
    steps = {"F_BN": 0.1, "F_CN": 0.1, "tau_k": 0.02, "tau_h": 0.02}
    forces = [f for f in frames if f.get("name") == "SeatForces"]
    bad = sum(1 for f in frames if "error" in f)
    ms = np.round(cols["time"] * 1000).astype(np.int64)
    row = {int(m): i for i, m in enumerate(ms)}
    with_forces = np.isfinite(np.stack([cols[q] for q in steps], 1)).all(1)
    got, worst = np.zeros(cols.size, bool), 0.0
    for f in forces:
        i = row.get(int(f["sig"]["TimeMs"]))
        if i is None:
            continue
        got[i] = True
        worst = max(worst, max(abs(f["sig"][q] - cols[q][i]) / s for q, s in steps.items()))
    return {"share": float(got[with_forces].mean()) if with_forces.any() else float("nan"), "worst_steps": worst,
            "malformed": bad, "frames": len(frames)}


def _thrust_check(report, truth, d) -> str:
    """Live's thrusts against the rule on the truth itself (no bands): found, and onset differences."""
    from seatforce import QUANTITIES
    from seatforce.events import detect_thrusts, weight_of
    from seatforce.readers.config import load_config
    x = np.stack([truth[q] for q in QUANTITIES], 1)
    ref = detect_thrusts(truth["time"], x, weight_N=weight_of(load_config(d / "trial.toml").body))
    live = report.get("thrusts", [])
    found, diffs = 0, []
    for r in ref:
        near = [t for t in live if abs(t["onset_s"] - r.onset_s) < 0.5]
        if near:
            found += 1
            diffs.append(1000 * (near[0]["onset_s"] - r.onset_s))
    extra = len(live) - found
    return (f"thrusts: live {len(live)}, in the truth {len(ref)}, found {found}"
            + (f" (onset {np.median(diffs):+.0f} ms median, {min(diffs):+.0f} to {max(diffs):+.0f})" if diffs else "")
            + (f", {extra} not in the truth" if extra else ""))


def _p(a, q):
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return 1000 * np.percentile(a, q) if a.size else np.nan


def print_run(r: dict) -> None:
    lat, dl = r["lat"], r["delay"]
    bus = r["bus"]
    sent = (r["report"].get("seat_bus") or {})
    bus_txt = (f"; seat bus: SeatForces for {100 * bus['share']:.1f} % of rows with forces, worst "
               f"{bus['worst_steps']:.2f} steps, {bus['malformed']} malformed, {sent.get('send_errors')} refused "
               "by the sender's bus" if bus else "")
    print(f"{r['tag']:34s} forces {100 * r['forces']:5.1f} %  latency p50 {_p(lat, 50):5.1f} p99 {_p(lat, 99):5.1f} "
          f"max {_p(lat, 100):6.1f} ms  delay p99 {_p(dl, 99):6.1f} ms  nRMSE {r['nrmse']:.3f} "
          f"({r['nrmse_est']:.3f} rows with forces)  load {r['load']}{bus_txt}")
    rep = r["report"]
    fp = rep.get("force_plate") or {}
    print(f"{'':34s} {r['thrusts']}; skipped {rep.get('skipped')} rows, {rep.get('force_timeouts')} blocks without "
          f"waiting longer for the force, plate lost {fp.get('lost')}; cadence: {rep.get('cadence', '')}")


def window_stages(d: Path) -> dict:
    """The windows live estimates, offline, each stage timed (ms per window, CPU time of this process)."""
    import seatforce.estimation.constrained as C
    import seatforce.estimation.estimator as E
    import seatforce.live.core as core
    from seatforce.live.core import MARKERS, offline_rows
    from seatforce.readers.config import load_config
    from seatforce.readers.forceplate import read_plate
    from seatforce.readers.video import track_video
    from seatforce.writers.forces import ForcesRowWriter
    cfg = load_config(d / "trial.toml")
    res, fps, _ = track_video(d / "video.avi", cfg)
    xy = np.stack([res.xy[m] for m in MARKERS], 1)[: res.k_led + int(20 * fps)]    # 20 s of windows
    plate = read_plate(d / "forceplate.log", cfg.forceplate)
    T: dict[str, list] = {}
    saved = []

    def timed(obj, name, label):
        real = getattr(obj, name)
        saved.append((obj, name, real))

        def wrapper(*a, **k):
            t0 = time.process_time()
            out = real(*a, **k)
            T.setdefault(label, []).append(time.process_time() - t0)
            return out
        setattr(obj, name, wrapper)
    timed(E.Estimator, "window_motion", "smooth")
    timed(E.Estimator, "span_problem", "QP build")
    timed(C.SpanProblem, "_solve", "QP solve")
    timed(C.SpanProblem, "_band_variance", "bands")
    timed(core.WindowEstimator, "estimate", "window")
    try:
        w = ForcesRowWriter(os.devnull)
        offline_rows(cfg, fps, xy, res.k_led, plate, w)
        w.close()
    finally:
        for obj, name, real in saved:
            setattr(obj, name, real)
    return {k: np.array(v[1:]) * 1000 for k, v in T.items()}    # the first window tunes the smoother


def print_stages(d: Path, run: dict) -> None:
    """Where the time goes: the window's split offline, the session's own per-stage counts, CPU per process."""
    load0 = _load()
    st = window_stages(d)
    print(f"  per window, offline on the same windows (CPU ms, load {load0} -> {_load()}): " + ", ".join(
        f"{k} p50 {np.median(v):.2f} p99 {np.percentile(v, 99):.2f}" for k, v in st.items()))
    stages = run["report"].get("stages_s", {})
    print("  in the session (wall ms): " + ", ".join(
        f"{k} p50 {1000 * v['p50']:.2f} p99 {1000 * v['p99']:.2f}" for k, v in stages.items() if v))
    print("  CPU of each process over the session (share of one core): " + ", ".join(
        f"{k} {100 * v:.0f} %" for k, v in sorted(run["cpu"].items(), key=lambda kv: -kv[1]) if v > 0.005))


def bench_live(ns_factory) -> None:
    print("\n== live: 40 s camera-like recordings played in real time; CAN in from a player process, forces out to a "
          "receiver process (udp_multicast, CAN FD), the page open in headless Chromium ==")
    ns = ns_factory()
    if ns is None:
        print("skipped (no network namespace here: needs root and iproute2)")
        return
    try:
        d60, d120 = recording(60), recording(120)
        kb = os.path.getsize(d60 / "video.avi") / (np.genfromtxt(d60 / "truth.csv", delimiter=",").shape[0] + 9)
        print(f"recordings: 640 x 480 MJPG, {kb / 1024:.0f} KB a frame (JPEG quality 90, textured room, noise 4 grey "
              f"levels); machine: {os.cpu_count()} cores, load {_load()}")
        runs = [run_live(d60, ns, tag="60 fps, quiet"),
                run_live(d60, ns, burn=1, tag="60 fps, beside 1 CPU-bound process"),
                run_live(d60, ns, burn=3, tag="60 fps, beside 3 CPU-bound processes"),
                run_live(d60, ns, burn=1, tag="60 fps, beside 1, --no-priority", extra=("--no-priority",)),
                run_live(d120, ns, tag="120 fps, quiet")]
        for r in runs:
            print_run(r)
        print("where the time goes (60 fps, quiet run):")
        print_stages(d60, runs[0])
        print("lag: accuracy against the whole delay (60 fps, quiet, page open)")
        for lag in (0, 2, 4, 6):
            r = run_live(d60, ns, lag=lag, tag=f"--lag {lag}", publish=False)
            print(f"  --lag {lag}: nRMSE {r['nrmse']:.3f} ({r['nrmse_est']:.3f} rows with forces), delay p50 "
                  f"{_p(r['delay'], 50):.1f} p99 {_p(r['delay'], 99):.1f} ms, latency p99 {_p(r['lat'], 99):.1f} ms, "
                  f"forces {100 * r['forces']:.1f} %, load {r['load']}")
    finally:
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)
