"""Loopback-only mode: tests, benchmarks and CI talk to twins on 127.0.0.0/8 and to nothing
else, not even to see a lab address fail.

With ``HANDOVER_LOOPBACK_ONLY=1`` in the environment (set by tests/conftest.py, by
``handover bench`` and by .ci/run) our drivers refuse a non-loopback address before they
open anything (``refuse_unless_loopback``), and ``install_guard`` adds an audit hook that
refuses every other connection, datagram or name lookup of this process that would leave the
machine: libraries included, whatever their own checks.
"""

from __future__ import annotations

import functools
import ipaddress
import os
import socket
import sys

from hardware.interfaces import ConnectionFailed

ENV = "HANDOVER_LOOPBACK_ONLY"
_installed = False
#: (event, host) of every operation refused in this process: a library may swallow the error
#: (``socket.getfqdn`` does), so tests look here too
refusals: list[tuple[str, object]] = []


def loopback_only() -> bool:
    return os.environ.get(ENV) == "1"


def is_loopback(host: object) -> bool:
    """127.0.0.0/8, ::1 or ``localhost``; a host name other than that is not (looking it
    up could itself send a packet)."""
    if isinstance(host, bytes):
        host = host.decode(errors="replace")
    return isinstance(host, str) and _is_loopback_name(host)


@functools.lru_cache(maxsize=1024)  # a simulator sends thousands of datagrams a second
def _is_loopback_name(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]").split("%")[0]).is_loopback
    except ValueError:
        return False


def refuse_unless_loopback(host: str, device: str) -> None:
    """In loopback-only mode, a device given a non-loopback address fails before it opens
    a socket, with a message that says why."""
    if loopback_only() and not is_loopback(host):
        raise ConnectionFailed(f"{device}: refusing to contact {host}: {ENV}=1 allows only "
                               "loopback addresses (127.0.0.0/8)")


def _leaves_machine(event: str, args: tuple) -> object | None:
    """The remote address an audited socket operation would reach, when it is not loopback."""
    if event in ("socket.connect", "socket.sendto", "socket.sendmsg"):
        sock, address = args[0], args[1]
        if address is None or sock.family not in (socket.AF_INET, socket.AF_INET6):
            return None
        host = address[0] if isinstance(address, tuple) else address
        return None if is_loopback(host) else host
    if event == "socket.getaddrinfo":
        host = args[0]
        return None if host is None or is_loopback(host) else host
    if event in ("socket.gethostbyname", "socket.gethostbyname_ex"):
        return None if is_loopback(args[0]) else args[0]
    if event == "socket.gethostbyaddr":  # a reverse lookup asks DNS, even for 127.x
        return args[0]
    if event == "socket.getnameinfo":  # (sockaddr,): the flags are not audited
        return None if is_loopback(args[0][0]) else args[0][0]
    return None


_AUDITED = frozenset({"socket.connect", "socket.sendto", "socket.sendmsg", "socket.getaddrinfo",
                      "socket.gethostbyname", "socket.gethostbyname_ex",
                      "socket.gethostbyaddr", "socket.getnameinfo"})


def _hook(event: str, args: tuple) -> None:
    # the hook sees every audit event of the process (imports, opens, pickles): cheap first
    if event not in _AUDITED or not loopback_only():
        return
    host = _leaves_machine(event, args)
    if host is not None:
        refusals.append((event, host))
        raise PermissionError(f"{ENV}=1: refused {event.removeprefix('socket.')} to {host} "
                              "(only 127.0.0.0/8 is allowed)")


def install_guard() -> None:
    """Refuse, for the rest of this process, traffic that would leave the loopback range
    whenever loopback-only mode is on (audit hooks cannot be removed; the hook checks the
    environment on each call, so it is inert when the mode is off)."""
    global _installed
    if not _installed:
        sys.addaudithook(_hook)
        _installed = True
