"""``tunnel-sim console`` without a browser: the oscillation judged against known synthetic signals, the
calibration factors read as the analysis wrote them, and the server's security and behaviour over real HTTP
with a real node on loopback Zenoh (token, Origin, Host, bodies, TLS + login off loopback, two consoles on one
rig, the node disappearing while the page is open)."""

from __future__ import annotations

import base64
import http.client
import json
import re
import shutil
import ssl
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tunnel_sim.aeroelastic.options.build import build_setup
from tunnel_sim.client import Tunnel
from tunnel_sim.config import SimConfig
from tunnel_sim.console.live import RigFeed
from tunnel_sim.console.server import ConsoleSecurityError, ConsoleServer
from tunnel_sim.console.signals import CalibrationFileError, load_calibration_factors, oscillation, strain_microstrain

from support.fixtures_publisher import free_tcp_endpoint  # noqa: E402
from support.waiting import wait_until  # noqa: E402
from test_node_e2e import NodeThread, client_session  # noqa: E402
from test_node_interlocks import _interlock_cfg  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
FS = 2000.0


# ------------------------------------------------------------------------------------------- signals (pure)
def _resonance_response(zeta: float, f_hz: float, n: int, seed: int) -> np.ndarray:
    """White noise through a second-order resonance (the plate's random response to turbulence, below flutter)."""
    from scipy.signal import bilinear, lfilter

    wn = 2 * np.pi * f_hz
    b, a = bilinear([wn**2], [1.0, 2 * zeta * wn, wn**2], FS)
    return lfilter(b, a, np.random.default_rng(seed).standard_normal(n + 50000))[-n:]


def test_a_limit_cycle_is_found_with_its_frequency_and_amplitude():
    t = np.arange(8000) / FS
    x = 3.0e-3 * np.sin(2 * np.pi * 25.3 * t + 0.4) + 3e-4 * np.random.default_rng(0).standard_normal(t.size)
    osc = oscillation(x, FS)
    assert osc.kind == "limit_cycle" and osc.frequency_hz == pytest.approx(25.3, abs=0.05)
    assert osc.amplitude == pytest.approx(3.0e-3, rel=0.02) and osc.envelope_cv < 0.05
    assert re.fullmatch(r"limit cycle 25\.3 Hz, amplitude (2\.9\d|3\.0\d?) mm", osc.text("mm", 1e3)), osc.text("mm", 1e3)


@pytest.mark.parametrize("name, x", [
    ("silence", np.zeros(8000)),
    ("digitiser noise", np.round(np.random.default_rng(1).standard_normal(8000) * 2) * 3e-4),
    ("random response, zeta 0.05", _resonance_response(0.05, 25.0, 8000, 4)),
    ("two cycles only", np.sin(2 * np.pi * 1.0 * np.arange(4000) / FS)),
])
def test_no_oscillation_rather_than_a_meaningless_amplitude(name, x):
    osc = oscillation(x, FS)
    assert osc.kind == "none" and osc.amplitude is None and osc.rms is None, (name, osc)
    assert osc.text("mm") == "no oscillation"


@pytest.mark.parametrize("zeta, seed", [(0.02, 2), (0.01, 3), (0.005, 1)])
def test_a_narrow_band_random_response_is_unsteady_with_an_rms_not_an_amplitude(zeta, seed):
    """The plate's response to turbulence near flutter: a line, but its envelope wanders (Rayleigh, cv ~0.52)."""
    x = _resonance_response(zeta, 25.0, 8000, seed)
    osc = oscillation(x, FS)
    assert osc.kind == "unsteady" and osc.amplitude is None and osc.envelope_cv > 0.25, osc
    assert osc.frequency_hz == pytest.approx(25.0, abs=1.0)
    assert osc.rms == pytest.approx(float(np.std(x)), rel=0.35)  # the line holds most of the power
    assert osc.text("V").startswith("unsteady 2") and "no steady amplitude" in osc.text("V")


def test_calibration_factors_are_read_as_the_analysis_writes_them(tmp_path):
    from analysis.calibration.factors import Calibration
    from analysis.calibration.io import save_calibration

    cal = Calibration(accelerometer_sensitivity_v_per_mps=0.93, accelerometer_sensitivity_uncertainty_v_per_mps=1e-3,
                      accelerometer_ac_coupling_hz=0.3, strain_factor_m_per_v=0.0123,
                      strain_factor_uncertainty_m_per_v=1e-5, strain_baseline_v=0.011)
    path = tmp_path / "cal.json"
    save_calibration(cal, path)
    got = load_calibration_factors(path)
    assert (got.accelerometer_sensitivity_v_per_mps, got.strain_factor_m_per_v, got.strain_baseline_v) == (0.93, 0.0123, 0.011)
    for text, message in (("{", "not JSON"), ('{"format": "other"}', "not a calibration file"),
                          ('{"format": "vwt-calibration", "version": 2}', "unsupported version 2"),
                          ('{"format": "vwt-calibration", "version": 1, "calibration": {"strain_factor_m_per_v": 1}}',
                           "accelerometer_sensitivity_v_per_mps must be a finite number")):
        path.write_text(text)
        with pytest.raises(CalibrationFileError, match=message):
            load_calibration_factors(path)


def test_strain_in_microstrain_inverts_the_bridge():
    from tunnel_sim.rig.instruments import quarter_bridge_ratio

    eps = np.array([-300e-6, 0.0, 120e-6])
    volts = 1000.0 * 5.0 * quarter_bridge_ratio(eps, 2.0)
    np.testing.assert_allclose(strain_microstrain(volts, 2.0, 5.0, 1000.0), eps * 1e6, rtol=1e-12, atol=1e-9)


# ------------------------------------------------------------------------------------------- the server
@pytest.fixture(scope="module")
def base_setup():
    return build_setup(SimConfig())


class Console:
    """A console (feed + server) on its own Zenoh session, in this process."""

    def __init__(self, endpoint: str, rig: str, **server_kwargs) -> None:
        self.session = client_session(endpoint)
        self.feed = RigFeed(self.session, rig)
        self.feed.start()
        self.server = ConsoleServer(self.feed, Tunnel(rig=rig, timeout_s=5.0, session=self.session), **server_kwargs)
        self.server.start()

    def request(self, method: str, path: str, body: bytes | None = None, headers: dict | None = None):
        conn = http.client.HTTPConnection("127.0.0.1", self.server.port, timeout=10)
        try:
            conn.request(method, path, body=body, headers=headers or {})
            r = conn.getresponse()
            return r.status, r.read(), dict(r.getheaders())
        finally:
            conn.close()

    def command(self, action: str, params: dict | None = None, token: str | None = "own", **headers):
        h = {"Content-Type": "application/json", "Origin": f"http://127.0.0.1:{self.server.port}", **headers}
        if token is not None:
            h["X-Console-Token"] = self.server.token if token == "own" else token
        status, body, _ = self.request("POST", "/api/command", json.dumps({"action": action, "params": params or {}}).encode(), h)
        return status, json.loads(body)

    def snapshot(self) -> dict:
        status, body, _ = self.request("GET", f"/api/snapshot?token={self.server.token}")
        assert status == 200
        return json.loads(body)

    def close(self) -> None:
        self.server.close()
        self.feed.close()
        self.session.close()


def test_the_console_serves_the_rig_and_guards_its_commands(base_setup):
    ep, rig = free_tcp_endpoint(), "console1"
    node = NodeThread(base_setup, _interlock_cfg(brake_mps2=5.0), ep, rig, fast=False)
    a = Console(ep, rig)
    b = Console(ep, rig)  # two consoles on one rig
    node.start()
    closed = False
    try:
        status, page, headers = a.request("GET", "/")
        assert status == 200 and a.server.token.encode() in page and b.server.token.encode() not in page
        assert "script-src 'self'" in headers["Content-Security-Policy"] and headers["X-Frame-Options"] == "DENY"
        assert a.server.token != b.server.token
        snap = wait_until(lambda: (s := a.snapshot()).get("state") and s["signals"]["strain"]["values"] and s, 30,
                          describe="a snapshot with state and signals")
        assert snap["node"]["alive"] and snap["signals"]["strain"]["unit"] == "microstrain"
        assert snap["signals"]["accelerometer"]["oscillation"] == "no oscillation"  # tunnel off: nothing oscillates
        # the commands, as the node answers them
        status, r = a.command("set_speed", {"speed_mps": 12.0})
        assert status == 200 and r["ok"] and r["summary"].startswith("accepted set_speed: idle")
        status, r = a.command("emergency_stop")
        assert status == 200 and r["ok"] and r["state"]["estop_latched"]
        status, r = a.command("start")
        assert status == 200 and not r["ok"] and r["interlock"] == "emergency_stop"
        assert r["error"].startswith("refused: start: interlock emergency_stop: the emergency stop is latched")
        # the other console sees the latch (same node, same state)
        wait_until(lambda: b.snapshot()["state"]["estop_latched"], 10, describe="console b seeing the latch")
        status, r = b.command("reset")
        assert status == 200 and r["ok"] and not r["state"]["estop_latched"]
        status, r = b.command("reset")
        assert not r["ok"] and r["error"] == "refused: reset: nothing is latched (no emergency stop to reset)"
        # bad requests: each refused with its reason, nothing sent to the node
        port = a.server.port
        assert a.command("start", token=None)[0] == 403
        assert a.command("start", token="x" * 43)[0] == 403
        assert a.command("start", token=b.server.token)[0] == 403  # the other console's token
        status, r = a.command("start", Origin="http://evil.example")
        assert status == 403 and "cross-origin" in r["error"]
        status, r = a.command("start", Origin=f"http://localhost:{port + 1}")
        assert status == 403
        status, r = a.command("start", Host="attacker.example")
        assert status == 421
        status, r = a.command("set_speed", {"speed_mps": 12.0, "extra": 1})
        assert status == 200 and r["error"].startswith("invalid: action 'set_speed' takes no parameter 'extra'")
        status, r = a.command("set_speed", {})
        assert r["error"].startswith("invalid: action 'set_speed' needs speed_mps")
        status, r = a.command("set_speed", {"speed_mps": 99.0})
        assert r["error"].startswith("refused: set_speed: tunnel speed 99 m/s is outside")
        h = {"Content-Type": "application/json", "X-Console-Token": a.server.token}
        assert a.request("POST", "/api/command", b"not json", h)[0] == 400
        assert a.request("POST", "/api/command", b'{"action": "start", "now": 1}', h)[0] == 400
        assert a.request("POST", "/api/command", b"x" * 5000, h)[0] == 413
        assert a.request("POST", "/api/command", b'{"action": "start"}', {**h, "Content-Type": "text/plain"})[0] == 415
        assert a.request("GET", "/api/stream")[0] == 403
        assert a.request("GET", "/api/snapshot?token=wrong")[0] == 403
        # the node disappears while the page is open: said, and commands refused at once, not queued
        node.close()
        closed = True
        wait_until(lambda: not a.snapshot()["node"]["alive"], 20, describe="the console seeing the node gone")
        status, r = a.command("start")
        assert status == 409 and r["node_gone"] and "the command was not sent" in r["error"]
        # what reached the node: the commands the consoles let through, and nothing the consoles refused
        from daq import wire

        events = [wire.decode(wire.Event, p) for k, p in node.node.sent if k == wire.event_key(rig)]
        reached = [json.loads(e.payload_json).get("action") for e in events if e.kind == wire.EventKind.COMMAND]
        assert reached == ["set_speed", "emergency_stop", "start", "reset", "reset", "set_speed"]
    finally:
        if not closed:
            node.close()
        a.close()
        b.close()


def test_off_loopback_needs_tls_and_a_login(tmp_path):
    session = client_session(free_tcp_endpoint())
    feed = RigFeed(session, "offhost")
    try:
        with pytest.raises(ConsoleSecurityError, match="needs TLS and a login"):
            ConsoleServer(feed, Tunnel(rig="offhost", session=session), host="0.0.0.0", port=0)
    finally:
        session.close()
    r = subprocess.run([sys.executable, "-m", "tunnel_sim.cli", "console", "--host", "0.0.0.0", "--port", "0",
                        "--connect", free_tcp_endpoint()], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        "tunnel-sim console: refusing to listen on 0.0.0.0: off this host the console needs TLS and a login "
        "(give --tls-cert, --tls-key and --login FILE)"]


def _off_loopback_address() -> str | None:
    """An address of this host that is not loopback (None if it has none)."""
    import socket

    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.connect(("192.0.2.1", 9))  # no packet is sent: picks the outgoing interface
            addr = s.getsockname()[0]
    except OSError:
        return None
    return None if addr.startswith("127.") else addr


@pytest.mark.skipif(shutil.which("openssl") is None, reason="no openssl to make a test certificate")
@pytest.mark.skipif(_off_loopback_address() is None, reason="this host has no address beyond loopback")
def test_with_tls_and_a_login_off_loopback_it_serves_and_warns(tmp_path):
    host = _off_loopback_address()
    cert, key, login = tmp_path / "cert.pem", tmp_path / "key.pem", tmp_path / "login.txt"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", str(key), "-out", str(cert),
                    "-days", "1", "-subj", f"/CN={host}"], check=True, capture_output=True, timeout=60)
    login.write_text("operator:correct-horse-battery\n")
    proc = subprocess.Popen([sys.executable, "-m", "tunnel_sim.cli", "console", "--host", host, "--port", "0",
                             "--connect", free_tcp_endpoint(), "--tls-cert", str(cert), "--tls-key", str(key), "--login",
                             str(login), "--duration", "60"], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        line = proc.stdout.readline()
        m = re.match(rf"tunnel-sim console: https://{re.escape(host)}:(\d+)/ \(rig default\)", line)
        assert m, line
        port = int(m.group(1))
        ctx = ssl.create_default_context(cafile=str(cert))
        ctx.check_hostname = False

        def get(auth: str | None):
            conn = http.client.HTTPSConnection(host, port, context=ctx, timeout=10)
            conn.request("GET", "/", headers={"Authorization": f"Basic {auth}"} if auth else {})
            r = conn.getresponse()
            r.read()
            conn.close()
            return r.status

        assert get(None) == 401
        assert get(base64.b64encode(b"operator:wrong").decode()) == 401
        assert get(base64.b64encode(b"operator:correct-horse-battery").decode()) == 200
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=30)
    assert f"WARNING: listening on {host}, beyond this host" in err


def test_the_command_line_listens_on_loopback_by_default_and_prints_its_address():
    proc = subprocess.Popen([sys.executable, "-m", "tunnel_sim.cli", "console", "--port", "0", "--connect",
                             free_tcp_endpoint(), "--duration", "30"], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        m = re.fullmatch(r"tunnel-sim console: http://127\.0\.0\.1:(\d+)/ \(rig default\)\n", line)
        assert m, line
        port = int(m.group(1))
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
        conn.request("GET", "/")
        assert conn.getresponse().status == 200
        conn.close()
        other = _off_loopback_address()
        if other is not None:  # not reachable from beyond this host
            import socket

            with pytest.raises(OSError):
                socket.create_connection((other, port), timeout=2).close()
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=30)
    assert "WARNING" not in err


def test_the_monitor_gives_an_lco_amplitude_only_for_a_limit_cycle():
    """``daq monitor``'s live spectrum, by the analysis's own criterion: a sine's amplitude, else "no oscillation"."""
    from viewer.monitor.spectrum import live_spectrum

    t = np.arange(8000) / FS
    sine = live_spectrum(0.5 * np.sin(2 * np.pi * 24.0 * t) + 0.01 * np.random.default_rng(0).standard_normal(t.size), FS)
    assert sine.lco_amplitude_v == pytest.approx(0.5, rel=0.05) and sine.oscillation.startswith("LCO amplitude 0.5")
    for x in (np.zeros(t.size), 0.01 * np.random.default_rng(1).standard_normal(t.size),
              _resonance_response(0.01, 24.0, t.size, 3)):
        sp = live_spectrum(x, FS)
        assert sp.lco_amplitude_v is None and sp.oscillation == "no oscillation", sp.envelope_cv
