"""Nothing a test, a benchmark or CI runs may send a packet outside 127.0.0.0/8."""

from __future__ import annotations

import socket
import sys
from urllib.parse import urlsplit

import pytest
import yaml
from conftest import REPO

from hardware import netguard
from hardware.interfaces import ConnectionFailed
from hardware.profile import is_placeholder, list_profiles


def addresses(node, where=""):
    """(field, value) of every host, address or URL in a profile's YAML."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from addresses(value, f"{where}.{key}" if where else key)
    elif isinstance(node, str) and where.rsplit(".", 1)[-1] in ("host", "address",
                                                                  "calibration_url"):
        yield where, node


def test_every_profile_names_only_loopback_addresses_or_placeholders():
    seen = 0
    for path in list_profiles():
        for field, value in addresses(yaml.safe_load(path.read_text())):
            seen += 1
            if field.endswith("calibration_url"):
                if value == "auto":
                    continue
                value = urlsplit(value).hostname
            assert is_placeholder(value) or netguard.is_loopback(value), (path.name, field,
                                                                          value)
    assert seen >= 5  # franka_sim's and the lab template's hosts are among them


def test_the_suite_runs_in_loopback_only_mode():
    assert netguard.loopback_only()


@pytest.fixture(autouse=True)
def forget_provoked_refusals():
    """The refusals a test here provokes on purpose are not the suite's (conftest fails a
    test on any other)."""
    before = len(netguard.refusals)
    yield
    del netguard.refusals[before:]


@pytest.mark.parametrize("event, args", [
    ("socket.connect", ("192.0.2.7", 49152)),
    ("socket.sendto", ("198.51.100.3", 49152)),
    ("socket.connect", ("::ffff:192.0.2.9", 80, 0, 0)),
])
def test_the_audit_hook_refuses_traffic_that_would_leave_the_machine(event, args):
    family = socket.AF_INET6 if ":" in args[0] else socket.AF_INET
    with socket.socket(family, socket.SOCK_DGRAM) as sock:
        # sys.audit raises the event without the syscall: the guard is tested, nothing is sent
        with pytest.raises(PermissionError, match=f"refused .* to {args[0]}"):
            sys.audit(event, sock, args)
        sys.audit(event, sock, ("127.9.8.7", 1) if family == socket.AF_INET else ("::1", 1, 0, 0))


def test_name_lookups_other_than_localhost_are_refused():
    with pytest.raises(PermissionError, match="getaddrinfo to pypi.org"):
        sys.audit("socket.getaddrinfo", "pypi.org", 443, 0, 0, 0)
    sys.audit("socket.getaddrinfo", "localhost", 443, 0, 0, 0)
    sys.audit("socket.getaddrinfo", "127.0.0.1", 443, 0, 0, 0)


def test_the_hook_is_inert_outside_loopback_only_mode(monkeypatch):
    monkeypatch.delenv(netguard.ENV)
    with socket.socket() as sock:
        sys.audit("socket.connect", sock, ("192.0.2.7", 80))  # checked, not performed


def _no_socket(*args, **kwargs):
    raise AssertionError("a socket was opened for a non-loopback device")


def test_drivers_refuse_a_lab_address_before_opening_any_socket(monkeypatch):
    from hardware.franka.devices import FrankaArm
    from hardware.netft import NetFTSensor

    monkeypatch.setattr(socket, "socket", _no_socket)
    monkeypatch.setattr(socket, "create_connection", _no_socket)
    sensor = NetFTSensor("192.0.2.7", 49152, calibration_url="http://192.0.2.7/netftapi2.xml",
                         timeout_s=0.2)
    with pytest.raises(ConnectionFailed, match="refusing to contact 192.0.2.7"):
        sensor.connect()
    local = NetFTSensor("127.0.0.1", 49152, calibration_url="http://192.0.2.8/x.xml")
    with pytest.raises(ConnectionFailed, match="refusing to contact 192.0.2.8"):
        local.connect()
    with pytest.raises(ConnectionFailed, match="ft_sensor|arm"):
        FrankaArm("192.0.2.9", timeout_s=0.2).connect()


def test_ci_runs_in_loopback_only_mode():
    ci = (REPO / ".ci" / "run").read_text()
    assert "export HANDOVER_LOOPBACK_ONLY=1" in ci and "make test" in ci


def test_reverse_lookups_are_refused_even_of_loopback_addresses():
    # a reverse lookup of 127.x that /etc/hosts does not answer goes to the DNS server
    with pytest.raises(PermissionError, match="gethostbyaddr to 127.163.31.230"):
        sys.audit("socket.gethostbyaddr", "127.163.31.230")
    assert socket.getfqdn("127.163.31.230") == "127.163.31.230"  # refused, so not resolved


def test_the_netft_emulator_serves_its_calibration_without_a_name_lookup():
    """http.server's own server_bind asks DNS for the server's name (socket.getfqdn, which
    swallows the guard's refusal): that query left the machine from every franka_sim run
    before the emulator named itself."""
    import urllib.request

    from hardware.netft.emulator import RDTEmulator

    with RDTEmulator(lambda: [0.0] * 6, "127.0.0.1", 0, rate_hz=100.0) as emu:
        with urllib.request.urlopen(emu.http_url, timeout=2) as resp:
            assert b"cfgcpf" in resp.read()
    assert netguard.refusals == []
