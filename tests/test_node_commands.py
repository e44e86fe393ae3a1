"""Command dispatch and scripts of the tunnel node (in process): every reply, every error class, script files,
and that a scripted run is reproducible block for block."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from daq import wire
from tunnel_sim.aeroelastic.options.build import build_setup
from tunnel_sim.config import SimConfig
from tunnel_sim.node.commands import ScriptError, boundary_index, dispatch, load_script, parse_script
from tunnel_sim.rig.simulation import RigSimulation


@pytest.fixture(scope="module")
def setup():
    return build_setup(SimConfig())


@pytest.fixture
def sim(setup):
    return RigSimulation(setup, 2)


def reply(sim, payload):
    data, ok = dispatch(sim, payload)
    obj = wire.decode_reply(data)
    assert obj["ok"] is ok
    return obj


@pytest.mark.parametrize("payload, cls", [
    (None, "malformed"), (b"", "malformed"), (b"\xff\xfe", "malformed"), (b"{", "malformed"), (b'"status"', "malformed"),
    (b'{"action": 3}', "malformed"), (b'{"action": "warp"}', "unknown"), (b'{"action": "set_alpha"}', "invalid"),
    (b'{"action": "set_alpha", "alpha_deg": true}', "invalid"), (b'{"action": "set_alpha", "alpha_deg": -Infinity}', "invalid"),
    (b'{"action": "status", "verbose": 1}', "invalid"),
])
def test_envelope_errors_are_classified_and_change_nothing(sim, payload, cls):
    before = sim.status()
    r = reply(sim, payload)
    assert r["error"].startswith(cls + ": ")
    assert sim.status() == before
    ev = sim.take_events()[-1]
    assert ev.kind == "command" and ev.payload["ok"] is False


def test_status_is_not_an_event_and_accepted_commands_are(sim):
    sim.take_events()
    assert reply(sim, wire.encode_command("status"))["state"]["run_state"] == "idle"
    assert sim.take_events() == []
    r = reply(sim, wire.encode_command("set_speed", speed_mps=12.5))
    assert r["state"]["speed_set_mps"] == 12.5
    ev = sim.take_events()
    assert ev[0].kind == "command" and ev[0].payload == {"action": "set_speed", "params": {"speed_mps": 12.5}, "ok": True}
    r = reply(sim, wire.encode_command("start"))
    kinds = [e.kind for e in sim.take_events()]
    assert kinds == ["state_change", "command"]  # the state change, then the command that caused it
    assert reply(sim, wire.encode_command("set_speed", speed_mps=60.0001))["error"].startswith("refused: set_speed")


def test_script_formats_and_errors(tmp_path):
    lst = tmp_path / "a.json"
    lst.write_text(json.dumps([{"t_s": 1.0, "action": "start"}, {"t_s": 0.0, "action": "set_speed", "speed_mps": 20}]))
    cmds = load_script(lst)
    assert [(c.t_s, c.action) for c in cmds] == [(0.0, "set_speed"), (1.0, "start")]
    lines = tmp_path / "b.jsonl"
    lines.write_text('# a comment\n{"t_s": 0.2, "action": "set_alpha", "alpha_deg": 1}\n\n{"t_s": 0.2, "action": "start"}\n')
    assert [c.action for c in load_script(lines)] == ["set_alpha", "start"]  # stable for equal times
    for entries, match in [([{"action": "start"}], "t_s"), ([{"t_s": -1, "action": "start"}], "t_s"),
                           ([{"t_s": 0, "action": "jump"}], "unknown action"), ([3], "expected an object"),
                           ([{"t_s": 0, "action": "set_speed"}], "needs speed_mps")]:
        with pytest.raises(ScriptError, match=match):
            parse_script(entries)
    bad = tmp_path / "c.json"
    bad.write_text("[{")
    with pytest.raises(ScriptError, match="not valid JSON"):
        load_script(bad)
    with pytest.raises(ScriptError, match="cannot read"):
        load_script(tmp_path / "missing.json")


def test_boundary_index():
    assert boundary_index(0.0, 0.1) == 0
    assert boundary_index(0.1, 0.1) == 1  # on a boundary (to rounding) counts as that boundary
    assert boundary_index(0.30000000000000004, 0.1) == 3
    assert boundary_index(0.31, 0.1) == 4


def test_block_size_does_not_change_the_physics(setup):
    """At a steady fan, blocks of 100 and 200 samples give the same truth (the block only groups DAQ samples).

    While the fan ramps, the speed staircase of the discrete systems restarts at every block boundary (that is
    where commands act), so the block size then changes the result within the speed quantum; not tested here.
    """
    def run(block_samples, n_blocks):
        cfg = SimConfig()
        cfg = cfg.replace(instruments=dataclasses.replace(
            cfg.instruments, daq=dataclasses.replace(cfg.instruments.daq, block_samples=block_samples)),
            tunnel=dataclasses.replace(cfg.tunnel, fan_time_constant_s=0.0))
        sim = RigSimulation(dataclasses.replace(setup, cfg=cfg), 4)
        sim.set_speed(30.0)
        sim.start()
        return np.concatenate([sim.step_block().truth.q_modal for _ in range(n_blocks)])

    a = run(200, 5)
    b = run(100, 10)
    # The aero steps are the same; only the marcher's chunks split differently (summation order).
    assert np.max(np.abs(a)) > 0
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.max(np.abs(a)))


# ---------------------------------------------------------------- hostile payloads (issue 18, cases 1 and 2)

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from daq.wire import strict_json  # noqa: E402
from tunnel_sim.node.commands import MAX_COMMAND_BYTES, MAX_ECHO_CHARS, decode_command  # noqa: E402

ERROR_CLASSES = ("malformed: ", "unknown: ", "invalid: ", "refused: ", "internal: ")
REPLY_LIMIT_BYTES = MAX_ECHO_CHARS + 200  # the clipped error plus the envelope and the cut notice


def _event_bytes(ev) -> int:
    return len(strict_json.dumps(ev.payload)) + len(ev.text.encode())


@pytest.mark.parametrize("payload, cls, says", [
    (b'{"action": "set_speed", "speed_mps": ' + b"1" * 100_000 + b"}", "malformed", "bytes"),
    (b'{"action": "set_speed", "speed_mps": ' + b"1" * 4000 + b"}", "invalid", "number"),   # under the size bound
    (b'{"action": "set_speed", "speed_mps": ' + b"1" * 400 + b"}", "invalid", "number"),    # too large for a float
    (b"[" * 1000 + b"]" * 1000, "malformed", "nested"),
    (b'{"action": "status", "x": ' + b"[" * 3000 + b"]" * 3000 + b"}", "malformed", "bytes"),
    (b'{"action": "status", "x": ' + b"[" * 9 + b"]" * 9 + b"}", "malformed", "nested"),
    (b'{"action": "' + b"x" * 10_000_000 + b'"}', "malformed", "bytes"),
    (b'{"action": "' + b"x" * 3000 + b'"}', "unknown", "cut"),
    (b'{"action": "set_speed", "speed_mps": "' + b"y" * 3000 + b'"}', "invalid", "cut"),
    (b'{"action": "set_speed", "speed_mps": {"a": [1, {"b": null}]}}', "invalid", "number"),
    (b'{"action": "status"}\xff\xfe', "malformed", "UTF-8"),
])
def test_hostile_payloads_get_a_bounded_classed_reply_and_change_nothing(sim, payload, cls, says):
    sim.take_events()
    before = sim.status()
    data, ok = dispatch(sim, payload)
    assert not ok and len(data) <= REPLY_LIMIT_BYTES
    r = wire.decode_reply(data)
    assert r["error"].startswith(cls + ": ") and says in r["error"], r["error"]
    assert sim.status() == before
    (ev,) = sim.take_events()
    assert ev.kind == "command" and ev.payload["ok"] is False
    assert _event_bytes(ev) <= 3 * REPLY_LIMIT_BYTES  # the error twice (text and payload) plus the clipped payload


def test_the_node_still_obeys_after_hostile_payloads(sim):
    for payload in (b"[" * 5000, b'{"action": "set_speed", "speed_mps": ' + b"9" * 5000 + b"}"):
        assert dispatch(sim, payload)[1] is False
    assert reply(sim, wire.encode_command("set_speed", speed_mps=20.0))["state"]["speed_set_mps"] == 20.0


_json = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=50),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=10), children, max_size=4),
    max_leaves=30)
_params = st.sampled_from(sorted({p for ps in wire.COMMAND_PARAMS.values() for p in ps}) + ["x", "action"])
_envelopes = st.builds(lambda action, params: {"action": action, **params},
                       st.sampled_from(sorted(wire.COMMAND_PARAMS)) | st.text(max_size=20),
                       st.dictionaries(_params, _json | st.integers(min_value=10**300, max_value=10**1000), max_size=3))


def _payloads():
    as_json = (_json | _envelopes).map(lambda o: json.dumps(o).encode())
    return st.binary(max_size=300) | as_json | st.builds(lambda n, c: c * n, st.integers(0, 3000), st.sampled_from([b"[", b"{", b'{"a":']))


@pytest.fixture(scope="module")
def shared_sim(setup):
    return RigSimulation(setup, 5)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(payload=_payloads())
def test_property_every_payload_gets_one_bounded_classed_reply(shared_sim, payload):
    shared_sim.take_events()
    data, ok = dispatch(shared_sim, payload)
    r = wire.decode_reply(data)
    assert r["ok"] is ok
    if not ok:
        assert r["error"].startswith(ERROR_CLASSES) and not r["error"].startswith("internal"), r["error"]
        assert len(data) <= REPLY_LIMIT_BYTES
    for ev in shared_sim.take_events():
        assert _event_bytes(ev) <= 3 * REPLY_LIMIT_BYTES


@settings(max_examples=200, deadline=None)
@given(payload=_payloads())
def test_property_decoder_returns_finite_params_or_a_classed_command_error(payload):
    try:
        action, params = decode_command(payload)
    except wire.CommandError as exc:
        assert str(exc).startswith(ERROR_CLASSES[:3]) and len(str(exc)) <= MAX_ECHO_CHARS + 40
        return
    assert len(payload) <= MAX_COMMAND_BYTES
    assert set(params) == set(wire.COMMAND_PARAMS[action])
    assert all(isinstance(v, float) and np.isfinite(v) for v in params.values())


@pytest.mark.parametrize("text, says", [
    ('[{"t_s": 1, "action": "set_speed", "speed_mps": ' + "1" * 5000 + "}]", "number"),
    ('[{"t_s": ' + "1" * 400 + ', "action": "start"}]', "t_s"),
    ('[{"t_s": 1, "action": "set_speed", "speed_mps": ' + "1" * 400 + "}]", "number"),
    ("[" * 100_000 + "]" * 100_000, "nested"),
])
def test_script_with_huge_numbers_or_nesting_is_one_script_error(tmp_path, text, says):
    f = tmp_path / "s.json"
    f.write_text(text)
    with pytest.raises(ScriptError, match=says) as info:
        load_script(f)
    assert "\n" not in str(info.value) and len(str(info.value)) < 600


def test_script_that_is_not_utf8_is_one_script_error(tmp_path):
    f = tmp_path / "s.json"
    f.write_bytes(b'[{"t_s": 1, "action": "st\xffart"}]')
    with pytest.raises(ScriptError, match="not UTF-8"):
        load_script(f)
