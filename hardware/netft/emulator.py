"""An ATI Net F/T stand-in that speaks RDT over UDP, for tests and simulated profiles.

It answers the RDT requests a Net F/T answers (start real-time streaming with a sample count,
stop, hardware bias) from whoever sent them, streams 36-byte records at ``rate_hz`` with wrenches
taken from ``source()`` (N and N·m), and serves netftapi2.xml and ``comm.cgi?comrdtrate=<Hz>``
over HTTP as the sensor's web server does. Hooks make it misbehave on purpose: drop or reorder
records, go silent, forget its client (a reboot), send malformed datagrams, set a status word.
"""

from __future__ import annotations

import math
import select
import socket
import threading
import time
import urllib.parse
from collections.abc import Callable, Sequence
import socketserver
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Self

from hardware.netft.protocol import (
    CMD_SET_BIAS,
    CMD_START_REALTIME,
    CMD_STOP,
    FORCE_UNITS_TO_N,
    TORQUE_UNITS_TO_NM,
    MalformedPacket,
    netftapi2_xml,
    pack_record,
    unpack_request,
)

WrenchSource = Callable[[], Sequence[float]]  # Fx Fy Fz in N, Tx Ty Tz in N·m
MAX_CATCH_UP = 20  # records sent at once when the emulator fell behind its schedule



class _LocalHTTPServer(ThreadingHTTPServer):
    """An HTTP server that names itself by its address: ``HTTPServer.server_bind`` looks its
    own address up in DNS (``socket.getfqdn``), a query that would leave the machine."""

    def server_bind(self) -> None:
        socketserver.TCPServer.server_bind(self)
        self.server_name, self.server_port = str(self.server_address[0]), self.server_address[1]


class RDTEmulator:
    """A Net F/T on ``host:port`` (port 0: an ephemeral one, see ``address``)."""

    def __init__(self, source: WrenchSource, host: str = "127.0.0.1", port: int = 0, *,
                 rate_hz: float = 1000.0, counts_per_force: float = 1_000_000.0,
                 counts_per_torque: float = 1_000_000.0, http_port: int | None = 0,
                 internal_rate_hz: float = 7000.0, force_units: str = "N",
                 torque_units: str = "N-m") -> None:
        if force_units not in FORCE_UNITS_TO_N or torque_units not in TORQUE_UNITS_TO_NM:
            raise ValueError(f"unknown units {force_units!r}/{torque_units!r}")
        self.source = source
        self.host, self._port, self._http_port = host, port, http_port
        self.counts_per_force, self.counts_per_torque = counts_per_force, counts_per_torque
        self.internal_rate_hz = internal_rate_hz
        self.force_units, self.torque_units = force_units, torque_units
        self._rate_hz = float(rate_hz)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._http: ThreadingHTTPServer | None = None
        self._http_thread: threading.Thread | None = None
        # stream state
        self.client: tuple[str, int] | None = None
        self._remaining: int | None = None  # None: until stopped
        self._seq = 0
        self._t_start = 0.0
        self._bias = [0.0] * 6
        # misbehaviour hooks
        self.status = 0
        self.silent = False
        self._drop = 0
        self._reorder = False
        self._held: bytes | None = None
        # what happened, for tests
        self.commands: list[tuple[int, int]] = []
        self.sent = 0
        self.source_error: str | None = None

    # ------------------------------------------------------------ lifecycle

    def start(self) -> Self:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind((self.host, self._port))
        sock.setblocking(False)
        self._sock = sock
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, name="rdt-emulator", daemon=True)
        self._thread.start()
        if self._http_port is not None:
            self._http = _LocalHTTPServer((self.host, self._http_port), self._handler())
            self._http.daemon_threads = True
            self._http_thread = threading.Thread(target=self._http.serve_forever,
                                                 kwargs={"poll_interval": 0.05},
                                                 name="rdt-emulator-http", daemon=True)
            self._http_thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        if self._http is not None:
            self._http.shutdown()
            self._http.server_close()
            self._http = None

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def address(self) -> tuple[str, int]:
        """Where RDT requests go."""
        assert self._sock is not None, "not started"
        return self._sock.getsockname()[:2]

    @property
    def port(self) -> int:
        return self.address[1]

    @property
    def http_url(self) -> str | None:
        """The netftapi2.xml URL, or ``None`` without the web server."""
        if self._http is None:
            return None
        host, port = self._http.server_address[:2]
        return f"http://{host}:{port}/netftapi2.xml"

    @property
    def rate_hz(self) -> float:
        return self._rate_hz

    @rate_hz.setter
    def rate_hz(self, value: float) -> None:
        if not 0 < value <= 10_000:
            raise ValueError(f"RDT rate must be in (0, 10000] Hz, got {value}")
        self._rate_hz = float(value)

    def xml(self) -> str:
        return netftapi2_xml(self.counts_per_force, self.counts_per_torque, self._rate_hz,
                             self.internal_rate_hz, self.force_units, self.torque_units,
                             self.status)

    # ------------------------------------------------------------ hooks

    def drop(self, n: int = 1) -> None:
        """The next ``n`` records are not sent (their sequence numbers are spent)."""
        with self._lock:
            self._drop += n

    def reorder(self) -> None:
        """The next record is held back and sent right after the one that follows it."""
        with self._lock:
            self._reorder = True

    def forget_client(self) -> None:
        """Stop streaming as a rebooted sensor does, until a new start request."""
        with self._lock:
            self.client = None

    def send_malformed(self, kind: str = "short") -> None:
        """Send one datagram that is not a record: ``short``, ``long`` or ``empty``."""
        payload = {"short": b"\x00" * 35, "long": b"\x00" * 40, "empty": b""}[kind]
        with self._lock:
            client = self.client
        if client is None or self._sock is None:
            raise RuntimeError("no client to send to")
        self._sock.sendto(payload, client)

    def wait_for_client(self, timeout_s: float = 2.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.client is not None:
                return True
            time.sleep(0.005)
        return False

    # ------------------------------------------------------------ serving

    def _serve(self) -> None:
        sock = self._sock
        assert sock is not None
        next_send = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            streaming = self.client is not None
            wait = min(max(next_send - now, 0.0), 0.05) if streaming else 0.05
            readable, _, _ = select.select([sock], [], [], wait)
            if readable:
                self._receive(sock)
                if self.client is not None and not streaming:
                    next_send = time.monotonic()  # a new stream starts at once
                continue
            if self.client is None:
                continue
            period = 1.0 / self._rate_hz
            now = time.monotonic()
            if now < next_send:
                continue
            due = min(MAX_CATCH_UP, int((now - next_send) / period) + 1)
            for _ in range(due):
                self._send_one(sock)
            next_send += due * period
            if now - next_send > 0.05:  # far behind (a loaded machine): do not burst
                next_send = now + period

    def _receive(self, sock: socket.socket) -> None:
        try:
            data, addr = sock.recvfrom(2048)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            return
        try:
            command, count = unpack_request(data)
        except MalformedPacket:
            return  # a Net F/T ignores what is not a request
        with self._lock:
            self.commands.append((command, count))
            if command == CMD_START_REALTIME:
                self.client = addr
                self._remaining = count or None
                self._seq = 0
                self._t_start = time.monotonic()
                self._held = None
            elif command == CMD_STOP:
                self.client = None
            elif command == CMD_SET_BIAS:
                try:
                    self._bias = [float(v) for v in self.source()]
                except Exception as exc:  # noqa: BLE001 - the source is the caller's code
                    self.source_error = repr(exc)

    def _send_one(self, sock: socket.socket) -> None:
        try:
            values = [float(v) for v in self.source()]
            if len(values) != 6 or not all(math.isfinite(v) for v in values):
                raise ValueError(f"source gave {values!r}, expected 6 finite numbers")
        except Exception as exc:  # noqa: BLE001 - a broken source makes the sensor silent
            self.source_error = repr(exc)
            return
        with self._lock:
            client = self.client
            if client is None:
                return
            self._seq += 1
            ft_seq = int((time.monotonic() - self._t_start) * self.internal_rate_hz)
            fu = FORCE_UNITS_TO_N[self.force_units]
            tu = TORQUE_UNITS_TO_NM[self.torque_units]
            counts = [round((v - b) / fu * self.counts_per_force)
                      for v, b in zip(values[:3], self._bias[:3])]
            counts += [round((v - b) / tu * self.counts_per_torque)
                       for v, b in zip(values[3:], self._bias[3:])]
            packet = pack_record(self._seq, ft_seq, self.status, counts)
            if self._remaining is not None:
                self._remaining -= 1
                if self._remaining <= 0:
                    self.client = None
            if self.silent:
                return
            if self._drop > 0:
                self._drop -= 1
                return
            if self._reorder:
                self._reorder = False
                self._held = packet
                return
            out = [packet]
            if self._held is not None:
                out.append(self._held)
                self._held = None
        for p in out:
            try:
                sock.sendto(p, client)
                self.sent += 1
            except OSError:
                pass  # the client went away; a sensor does not care

    def _handler(self) -> type[BaseHTTPRequestHandler]:
        emulator = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                url = urllib.parse.urlsplit(self.path)
                if url.path == "/netftapi2.xml":
                    self._reply(200, emulator.xml(), "text/xml")
                elif url.path == "/comm.cgi":
                    query = urllib.parse.parse_qs(url.query)
                    try:
                        if "comrdtrate" in query:
                            emulator.rate_hz = float(query["comrdtrate"][0])
                    except ValueError as exc:
                        self._reply(400, str(exc), "text/plain")
                        return
                    self._reply(200, "<html><body>saved</body></html>", "text/html")
                else:
                    self._reply(404, "not found", "text/plain")

            def _reply(self, code: int, body: str, kind: str) -> None:
                data = body.encode()
                self.send_response(code)
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, *args) -> None:
                pass  # quiet in tests

        return Handler


def main(argv: list[str] | None = None) -> None:
    """Run an emulator on its own: ``python -m hardware.netft.emulator --rate 1000``. Serves a
    slowly varying wrench, prints ``READY <rdt port> <netftapi2.xml URL>``, and stops on
    SIGTERM or when its stdin closes."""
    import argparse
    import signal
    import sys

    from hardware.netguard import install_guard

    install_guard()  # loopback-only mode (tests) holds in this process too

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=0, help="RDT port (0: any free one)")
    parser.add_argument("--http-port", type=int, default=0, help="web port (0: any free one)")
    parser.add_argument("--rate", type=float, default=1000.0, help="RDT rate in Hz")
    args = parser.parse_args(argv)
    t0 = time.monotonic()

    def source() -> list[float]:
        t = time.monotonic() - t0
        return [math.sin(t), math.cos(t), -9.81, 0.0, 0.01 * math.sin(t), 0.0]

    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())

    def watch_stdin() -> None:
        try:
            while sys.stdin.read(1024):
                pass
        except (OSError, ValueError):
            pass
        done.set()

    threading.Thread(target=watch_stdin, daemon=True).start()
    with RDTEmulator(source, args.host, args.port, rate_hz=args.rate,
                     http_port=args.http_port) as emu:
        print(f"READY {emu.port} {emu.http_url}", flush=True)
        while not done.wait(0.2):
            pass


if __name__ == "__main__":
    main()
