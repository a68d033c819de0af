"""The operator's page of a live session (``seatforce live --serve HOST:PORT``).

A process of its own serves, with the standard library's
ThreadingHTTPServer, at http://HOST:PORT/:

- ``/``: the page (``static/index.html``, ``live.js``, ``live.css``: shipped
  in the package, nothing fetched from other hosts), which draws on
  <canvas> elements the twelve quantities of the last 10 s scrolling with
  their 95 % bands, shows the latest camera frame with the tracked markers
  drawn on it, and the session's counters;
- ``/data?after=SEQ``: JSON of the rows after row SEQ (the last 12 s when the
  page is new or reloaded), the counters, latency and delay figures, and the
  session's extensor thrusts (onset, end, peak values; an open one with its
  onset only);
- ``/frame.jpg``: the latest camera frame (JPEG, from the camera process).

The page polls ``/data`` about 7 times a second, the frame (5 a second) when new.  The estimator
only sends each block's rows down a pipe, so serving costs it no latency.
"""
from __future__ import annotations

import collections
import json
import math
import multiprocessing as mp
import threading
import time
import uuid
from importlib import resources

import numpy as np

from ..quantities import QUANTITIES

from ..errors import TrialError


HISTORY_S = 12.0
STATIC = {"/": ("index.html", "text/html; charset=utf-8"),
          "/index.html": ("index.html", "text/html; charset=utf-8"),
          "/live.js": ("live.js", "text/javascript; charset=utf-8"),
          "/live.css": ("live.css", "text/css; charset=utf-8")}


def static_file(name: str) -> bytes:
    return (resources.files("seatforce") / "live" / "static" / name).read_bytes()


def _num(v):
    v = float(v)
    return round(v, 5) if math.isfinite(v) else None


MAX_THRUSTS = 100
"""Thrusts the page keeps (the newest)."""


def thrust_dict(ev) -> dict:
    """A ThrustEvent (complete) or ThrustOnset (still open) as the page's JSON object."""
    keys = ("onset_s", "detected_s", "peak_s", "end_s", "peak_F_BN", "peak_F_BN_lo", "peak_F_BN_hi", "peak_F_CN",
            "peak_F_CN_lo", "peak_F_CN_hi", "peak_tau_h", "peak_tau_h_lo", "peak_tau_h_hi")
    out = {k: _num(getattr(ev, k)) if hasattr(ev, k) else None for k in keys}
    out["open"] = not hasattr(ev, "end_s")
    out["complete"] = bool(getattr(ev, "complete", False))
    return out


class _State:
    """What the page shows, shared by the server's threads."""

    def __init__(self):
        self.lock = threading.Lock()
        self.rows = collections.deque()        # (seq, t, latency, delay, x (12,), lo, hi)
        self.thrusts: list[dict] = []          # in onset order; an open one last
        self.seq = 0
        self.counters = {}
        self.jpeg = None
        self.jpeg_seq = 0
        self.session = uuid.uuid4().hex[:12]
        self.ended = False
        self.refused_hosts = set()

    def refused(self, host: str) -> None:
        """One line on stderr for the first few foreign Host headers (not one per request)."""
        import sys
        with self.lock:
            if len(self.refused_hosts) >= 3 or host in self.refused_hosts:
                return
            self.refused_hosts.add(host)
        print(f"seatforce: page: refused a request for host {host[:80]!r} (not this page's address: "
              "DNS rebinding?)", file=sys.stderr, flush=True)

    def add(self, t, x, lo, hi, lat, delay, counters, onsets=(), events=()):
        with self.lock:
            for i in range(len(t)):
                self.seq += 1
                self.rows.append((self.seq, float(t[i]), float(lat), float(delay[i]), x[i], lo[i], hi[i]))
            while self.rows and self.rows[0][1] < self.rows[-1][1] - HISTORY_S:
                self.rows.popleft()
            self.counters = counters
            for on in onsets:          # confirmed: shown open from its onset
                self.thrusts.append(on)
            for ev in events:          # its end known: the open one replaced by the whole event
                self.thrusts = [d for d in self.thrusts if not (d["open"] and d["onset_s"] == ev["onset_s"])]
                self.thrusts.append(ev)
                self.thrusts.sort(key=lambda d: d["onset_s"] if d["onset_s"] is not None else math.inf)
            del self.thrusts[:-MAX_THRUSTS]

    def data(self, after: int) -> bytes:
        with self.lock:
            rows = [r for r in self.rows if r[0] > after] if after >= 0 else list(self.rows)
            t_last = self.rows[-1][1] if self.rows else None
            recent = [r for r in self.rows if t_last is not None and r[1] >= t_last - 10.0]
            body = {"session": self.session, "names": list(QUANTITIES), "ended": self.ended,
                    "counters": self.counters, "frame": self.jpeg_seq, "seq": self.seq,
                    "latency_ms": _figures([r[2] for r in recent]), "delay_ms": _figures([r[3] for r in recent]),
                    "thrusts": list(self.thrusts),
                    "rows": [[seq, _num(t), _num(la), [_num(v) for v in x], [_num(v) for v in lo],
                              [_num(v) for v in hi], _num(de)] for seq, t, la, de, x, lo, hi in rows]}
        return json.dumps(body, allow_nan=False).encode()


def _figures(values) -> dict:
    """last, p50 and p99 (ms) of the last 10 s of a per-row figure (s), or None each."""
    a = np.asarray(values, float)
    a = a[np.isfinite(a)]
    if not a.size:
        return {"last": None, "p50": None, "p99": None}
    return {"last": _num(1000 * a[-1]), "p50": _num(1000 * np.percentile(a, 50)),
            "p99": _num(1000 * np.percentile(a, 99))}


LOCAL_NAMES = ("localhost",)
"""Host names always allowed in a request's Host header (with IP literals,
the bound address and this machine's name)."""


def _split_host(value: str) -> tuple[str, str]:
    """A Host header's (host, port) ("" when absent); IPv6 in brackets."""
    v = value.strip().lower()
    if v.startswith("["):
        h, _, rest = v[1:].partition("]")
        return h, rest[1:] if rest.startswith(":") else ""
    h, sep, port = v.rpartition(":")
    return (h, port) if sep and port.isascii() and port.isdigit() else (v, "")


def host_allowed(value: str | None, bound: str, port: int) -> bool:
    """Whether a request's Host header names this page: an IP literal (which
    no DNS rebinding can take over), the bound address, a localhost name or
    this machine's name, and the page's own port if one is given.  A request
    without a Host header (HTTP/1.0; no browser sends one) is allowed."""
    import ipaddress
    import socket
    if value is None:
        return True
    host, p = _split_host(value)
    if p and p != str(port):
        return False
    host = host.rstrip(".")
    if host in LOCAL_NAMES or host == bound.lower().strip("[]") or host == socket.gethostname().lower():
        return True
    try:
        ipaddress.ip_address(host)
    except ValueError:
        return False
    return True


def _handler(state: _State, bound: str, port_of):
    from http.server import BaseHTTPRequestHandler
    from urllib.parse import parse_qs, urlsplit

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *a):   # quiet: the session's stderr is the operator's
            pass

        def _foreign(self) -> bool:
            """Refuse (421) a request whose Host header is not this page's (DNS rebinding)."""
            host = self.headers.get("Host")
            if host_allowed(host, bound, port_of()):
                return False
            state.refused(host)
            self._send(b"this page is served for its own address only", "text/plain", 421)
            return True

        def _send(self, body: bytes, ctype: str, status: int = 200):
            self.send_response(status)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def do_GET(self):
            url = urlsplit(self.path)
            try:
                if self._foreign():
                    return
                if url.path in STATIC:
                    name, ctype = STATIC[url.path]
                    self._send(static_file(name), ctype)
                elif url.path == "/data":
                    q = parse_qs(url.query)
                    try:
                        after = int(q.get("after", ["-1"])[0])
                    except ValueError:
                        after = -1
                    self._send(state.data(after), "application/json")
                elif url.path == "/frame.jpg":
                    with state.lock:
                        jpg = state.jpeg
                    if jpg is None:
                        self._send(b"no frame yet", "text/plain", 404)
                    else:
                        self._send(jpg, "image/jpeg")
                else:
                    self._send(b"not found", "text/plain", 404)
            except (BrokenPipeError, ConnectionResetError):
                pass   # the browser went away (a reload): nothing to do

    return Handler


def _server_class(host: str):
    """ThreadingHTTPServer, over IPv6 for an IPv6 literal (``::1``, ``::``)."""
    import socket
    from http.server import ThreadingHTTPServer
    if ":" not in host:
        return ThreadingHTTPServer

    class Server6(ThreadingHTTPServer):
        address_family = socket.AF_INET6
    return Server6


def _serve_main(host, port, rows_conn, jpeg_conn, ready):
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # Ctrl-C is the session's: it ends us by closing the pipes
    from .cadence import name, protect
    name("page")
    protect("page")     # nice 10: the page may lag; the estimator and the camera must not (2 cores)
    state = _State()
    bound = {}
    try:
        httpd = _server_class(host)((host, port), _handler(state, host, lambda: bound["port"]))
        bound["port"] = httpd.server_address[1]
    except OSError as exc:
        ready.send(("error", str(exc)))
        return
    httpd.daemon_threads = True
    ready.send(("ok", httpd.server_address[1]))

    def rows():
        try:
            while True:
                state.add(*rows_conn.recv())
        except (EOFError, OSError):
            state.ended = True
            time.sleep(0.5)          # the page shows "ended" before the server goes
            httpd.shutdown()

    def frames():
        try:
            while True:
                jpg = jpeg_conn.recv_bytes()
                with state.lock:
                    state.jpeg = jpg
                    state.jpeg_seq += 1
        except (EOFError, OSError):
            pass

    threading.Thread(target=rows, daemon=True).start()
    threading.Thread(target=frames, daemon=True).start()
    try:
        httpd.serve_forever(poll_interval=0.1)
    finally:
        httpd.server_close()


class PageServer:
    """The page's process, seen from the session: :meth:`publish` each block's
    rows, :meth:`jpeg_sender` is the pipe end the camera process sends frames
    down.  address : (host, port); port 0 picks a free one (``url`` tells)."""

    def __init__(self, address, *, bands: bool = True):
        host, port = address
        ctx = mp.get_context("spawn")
        rows_r, self._rows = ctx.Pipe(duplex=False)
        self._jpeg_r, self._jpeg_w = ctx.Pipe(duplex=False)
        ready_r, ready_w = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_serve_main, name="seatforce-page", daemon=True,
                                 args=(host, int(port), rows_r, self._jpeg_r, ready_w))
        self._proc.start()
        rows_r.close(); ready_w.close()
        try:
            status, value = ready_r.recv()
        except EOFError:
            status, value = "error", "the page server ended before it started"
        ready_r.close()
        if status != "ok":
            self._proc.join(timeout=5)
            raise TrialError(f"--serve {host}:{port}", f"cannot serve the page: {value}")
        self.port = int(value)
        shown = f"[{host}]" if ":" in host else host
        self.url = f"http://{shown}:{self.port}/"
        self.bands = bands

    def jpeg_sender(self):
        return self._jpeg_w

    def publish(self, out) -> None:
        """Send one block (:class:`seatforce.live.core.BlockOut`) to the page."""
        res = out.rows
        m = res.t.size
        nan = np.full((m, 12), np.nan)
        lo = res.lo if self.bands and res.lo is not None else nan
        hi = res.hi if self.bands and res.hi is not None else nan
        up = out.thrusts
        onsets = [thrust_dict(o) for o in up.onsets] if up is not None else []
        events = [thrust_dict(e) for e in up.events] if up is not None else []
        try:
            self._rows.send((res.t, res.x, lo, hi, out.latency_s, np.asarray(out.delay_s, float), out.counters,
                             onsets, events))
        except OSError:
            pass       # the page has gone: the session goes on

    def close(self) -> None:
        for c in (self._rows, self._jpeg_w, self._jpeg_r):
            try:
                c.close()
            except OSError:
                pass
        self._proc.join(timeout=3)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout=2)
