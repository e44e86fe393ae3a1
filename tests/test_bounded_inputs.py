"""Issue 32, cases 6-8: range arguments, configuration floats and JSON files that cannot crash or hang a command.

Each case runs the real command line (``tunnel-sim``, ``daq``, ``analysis`` via their ``main``) or the real
loader, and checks the documented outcome: a one-line error naming the input and exit status 2, before
anything is built. The parsers are also driven by Hypothesis with arbitrary text.
"""

from __future__ import annotations

import json
import math
import os
import threading
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from daq.wire import arguments, strict_json

SAMPLE = Path(__file__).resolve().parents[1] / "recordings" / "samples" / "alpha0-onset"


def _run_main(main, argv, capsys):
    """Exit status and stderr lines of a command-line ``main`` (SystemExit and return values alike)."""
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    return code, err


# ---------------------------------------------------------------- case 6: ranges on the command lines

@pytest.mark.parametrize("argv, needle", [
    (["campaign", "--speeds", "0:inf:1"], "not a finite number"),
    (["campaign", "--speeds", "38:50:1e-12"], "more than the 1000 allowed"),
    (["campaign", "--speeds", "38:50:-1"], "step must be positive"),
    (["campaign", "--speeds", "50:38:1"], "below start"),
    (["campaign", "--speeds=-5,40"], "outside the allowed range"),
    (["campaign", "--speeds", "38:90:2"], "above the tunnel's 60 m/s"),
    (["campaign", "--alphas", "0,nan"], "not a finite number"),
    (["campaign", "--alphas", "0:1e308:1e-300"], "more than the 1000 allowed"),
    (["campaign", "--dwell", "inf"], "not a finite number"),
    (["theory", "--duration", "inf", "--out", "x"], "not a finite number"),
    (["theory", "--speeds", "10:52:0", "--out", "x"], "step must be positive"),
    (["flutter", "--range", "5:inf"], "not a finite number"),
    (["flutter", "--sweep", "--speeds", "1:300:1e-9"], "more than the 1000 allowed"),
    (["lco", "--speed", "40", "--duration", "1e300"], "outside the allowed range"),
    (["run", "--duration", "nan"], "not a finite number"),
    (["router", "--listen", "tcp/127.0.0.1:0", "--duration=-1"], "outside the allowed range"),
])
def test_tunnel_sim_range_arguments_fail_in_one_line_with_status_2(argv, needle, capsys, tmp_path, monkeypatch):
    from tunnel_sim.cli import main

    monkeypatch.chdir(tmp_path)  # nothing may be written, and nothing is: the check comes first
    code, err = _run_main(main, argv, capsys)
    assert code == 2
    assert len(err) == 1 and needle in err[0], err
    assert any(a.split("=")[0] in err[0] for a in argv if a.startswith("--"))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv, needle", [
    (["lco", "x.mcap", "--calibration", "c.json", "--critical-band", "15,inf"], "not a finite number"),
    (["lco", "x.mcap", "--calibration", "c.json", "--critical-band", "40,15"], "must be below"),
    (["lco", "x.mcap", "--calibration", "c.json", "--highpass-hz", "nan"], "not a finite number"),
    (["flutter", "x.mcap", "--calibration", "c.json", "--settle-s", "1e999"], "not a finite number"),
    (["calibrate", "x.mcap", "--out", "c.json", "--settle-s=-1"], "outside the allowed range"),
])
def test_analysis_number_arguments_fail_in_one_line_with_status_2(argv, needle, capsys):
    from analysis.cli import main

    code, err = _run_main(main, argv, capsys)
    assert code == 2 and len(err) == 1 and needle in err[0], err


@pytest.mark.parametrize("argv", [["record", "--duration", "inf"], ["record", "--rotate-size-mb", "nan"]])
def test_daq_number_arguments_fail_in_one_line_with_status_2(argv, capsys):
    from daq.cli import main

    code, err = _run_main(main, argv, capsys)
    assert code == 2 and len(err) == 1 and "not a finite number" in err[0], err


def test_range_parser_gives_the_inclusive_grid():
    assert arguments.parse_values("10:52:2", "--speeds") == tuple(10.0 + 2 * i for i in range(22))
    assert arguments.parse_values("0.1:0.3:0.1", "x") == pytest.approx((0.1, 0.2, 0.3))
    assert arguments.parse_values("1, 2,3", "x") == (1.0, 2.0, 3.0)
    assert arguments.parse_interval("5:150", "--range") == (5.0, 150.0)
    assert len(arguments.parse_values("0:999:1", "x")) == 1000


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=60))
def test_range_parser_on_any_text_gives_bounded_finite_values_or_its_error(text):
    try:
        values = arguments.parse_values(text, "--speeds", 0.0, 300.0, lo_open=True)
    except arguments.ArgumentRangeError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("--speeds ")
        return
    assert 1 <= len(values) <= arguments.MAX_RANGE_VALUES
    assert all(math.isfinite(v) and 0.0 < v <= 300.0 for v in values)


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True, allow_infinity=True),
       st.floats(allow_nan=True, allow_infinity=True))
def test_range_parser_on_any_three_floats_never_overflows_or_allocates(start, stop, step):
    text = f"{start!r}:{stop!r}:{step!r}"
    try:
        values = arguments.parse_values(text, "--alphas")
    except arguments.ArgumentRangeError:
        return
    assert 1 <= len(values) <= arguments.MAX_RANGE_VALUES and all(math.isfinite(v) for v in values)


# ---------------------------------------------------------------- case 7: every float of the configuration

@pytest.mark.parametrize("section, key, value", [
    ("instruments.strain_gauge", "angle_deg", "inf"),
    ("instruments.strain_gauge", "angle_deg", "nan"),
    ("instruments.strain_gauge", "angle_deg", "1e6"),
    ("instruments.accelerometer", "x_m", "nan"),
    ("instruments.accelerometer", "y_m", "nan"),
    ("instruments.strain_gauge", "y_m", "nan"),
    ("instruments.strain_gauge", "x_m", "-inf"),
])
def test_config_rejects_non_finite_and_out_of_range_floats_naming_the_key(section, key, value, tmp_path, capsys):
    from tunnel_sim.cli import main

    path = tmp_path / "c.toml"
    path.write_text(f"[{section}]\n{key} = {value}\n", encoding="utf-8")
    code, err = _run_main(main, ["config", "--config", str(path)], capsys)
    assert code == 2 and len(err) == 1 and f"{section}.{key}" in err[0], err


def test_every_float_of_the_configuration_is_checked_finite_even_without_a_range():
    import dataclasses

    from tunnel_sim.config import ConfigError, SimConfig

    cfg = SimConfig()
    checked = 0

    def floats(obj, prefix):
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if dataclasses.is_dataclass(v):
                yield from floats(v, f"{prefix}{f.name}.")
            elif isinstance(v, float):
                yield f"{prefix}{f.name}", v

    from tunnel_sim.config_toml import config_from_dict

    for dotted, _ in floats(cfg, ""):
        *path, name = dotted.split(".")
        data: dict = {}
        node = data
        for part in path:
            node = node.setdefault(part, {})
        node[name] = math.nan
        with pytest.raises(ConfigError, match=dotted.replace(".", r"\.")):
            config_from_dict(data)
        checked += 1
    assert checked >= 40  # the walk saw the whole configuration


# ---------------------------------------------------------------- case 8: JSON files bounded; calibration plausible

def _calibration(**changes):
    doc = json.loads((SAMPLE / "calibration.json").read_text(encoding="utf-8"))
    doc["calibration"].update(changes)
    return doc


def test_calibration_nested_100000_deep_is_a_bad_calibration_file_with_status_2(tmp_path, capsys):
    from analysis.cli import main

    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000, encoding="utf-8")
    code, err = _run_main(main, ["lco", str(SAMPLE / "recording.mcap"), "--calibration", str(deep)], capsys)
    assert code == 2 and len(err) == 1, err
    assert "bad calibration file" in err[0] and "nested" in err[0] and str(deep) in err[0]


@pytest.mark.parametrize("field, value, needle", [
    ("accelerometer_sensitivity_v_per_mps", 1e9, "not within a factor 1000"),
    ("accelerometer_sensitivity_v_per_mps", 1e-9, "not within a factor 1000"),
    ("strain_factor_m_per_v", 3.0e3, "not within a factor 1000"),
    ("strain_factor_uncertainty_m_per_v", -1.0, "must be >= 0"),
    ("accelerometer_sensitivity_uncertainty_v_per_mps", 5.0, "below"),
    ("accelerometer_ac_coupling_hz", 1e5, "must lie in"),
    ("strain_baseline_v", 1e12, "within"),
])
def test_implausible_calibration_is_refused_naming_the_field(field, value, needle, tmp_path, capsys):
    from analysis.cli import main

    path = tmp_path / "cal.json"
    path.write_text(json.dumps(_calibration(**{field: value})), encoding="utf-8")
    code, err = _run_main(main, ["lco", str(SAMPLE / "recording.mcap"), "--calibration", str(path)], capsys)
    assert code == 2 and len(err) == 1, err
    assert "bad calibration file" in err[0] and f"calibration.{field}" in err[0] and needle in err[0], err


def test_the_sample_calibration_is_plausible():
    from analysis.calibration.io import load_calibration

    cal = load_calibration(SAMPLE / "calibration.json")
    assert cal.accelerometer_sensitivity_v_per_mps == pytest.approx(1.0, rel=1e-3)


def test_calibration_of_a_fifo_or_dev_zero_is_refused_without_hanging(tmp_path):
    from analysis.calibration.io import load_calibration
    from analysis.inputs.recording import AnalysisInputError

    fifo = tmp_path / "cal.json"
    os.mkfifo(fifo)
    link = tmp_path / "zero.json"
    link.symlink_to("/dev/zero")
    for path in (fifo, link):
        outcome: list = []
        t = threading.Thread(target=lambda p=path, out=outcome: out.append(_catch(load_calibration, p, AnalysisInputError)),
                             daemon=True)
        t.start()
        t.join(10.0)
        if t.is_alive():  # unblock the reader so that the test process can end
            with open(fifo, "wb", buffering=0):
                pass
            pytest.fail(f"{path}: the calibration reader blocked")
        assert outcome and "not a regular file" in outcome[0], outcome


def _catch(fn, arg, exc_type):
    try:
        fn(arg)
    except exc_type as exc:
        return str(exc)
    return "no error"


@pytest.mark.parametrize("loader", ["theory", "script"])
def test_other_json_readers_refuse_deep_nesting_in_one_line(loader, tmp_path):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000, encoding="utf-8")
    if loader == "theory":
        from analysis.inputs.recording import AnalysisInputError
        from analysis.report.theory import load_theory

        with pytest.raises(AnalysisInputError, match="nested 100000 deep"):
            load_theory(deep)
    else:
        from tunnel_sim.node.commands import ScriptError, load_script

        with pytest.raises(ScriptError, match="nested 100000 deep"):
            load_script(deep)


def test_flutter_onset_document_too_deep_is_a_failed_step_not_a_crash(tmp_path):
    with pytest.raises(strict_json.JsonInputError, match="flutter onset document: nested"):
        path = tmp_path / "onset.json"
        path.write_text("{\"a\":" * 1000 + "1" + "}" * 1000, encoding="utf-8")
        strict_json.load_file(path, "flutter onset document")


def test_bounded_reader_refuses_large_files_and_non_strict_tokens(tmp_path):
    big = tmp_path / "big.json"
    big.write_bytes(b" " * 2048)
    with pytest.raises(strict_json.JsonInputError, match="more than the 1024"):
        strict_json.load_file(big, "x", max_bytes=1024)
    with pytest.raises(strict_json.JsonInputError, match="NaN is not JSON"):
        strict_json.loads_bounded("[NaN]", "x")
    assert strict_json.loads_bounded('{"a": "[[[[\\"]]"}', "x", max_depth=1) == {"a": '[[[["]]'}


@settings(max_examples=300, deadline=None)
@given(st.recursive(st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False, allow_infinity=False)
                    | st.text(max_size=8),
                    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
                    max_leaves=30))
def test_bounded_reader_reads_what_strict_json_writes_and_counts_depth_right(obj):
    text = strict_json.dumps(obj)

    def depth(o):
        if isinstance(o, list):
            return 1 + max((depth(v) for v in o), default=0)
        if isinstance(o, dict):
            return 1 + max((depth(v) for v in o.values()), default=0)
        return 0

    assert strict_json.loads_bounded(text, "x", max_depth=depth(obj)) == json.loads(text)
    if depth(obj) > 0:
        with pytest.raises(strict_json.JsonInputError, match="nested"):
            strict_json.loads_bounded(text, "x", max_depth=depth(obj) - 1)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_bounded_reader_on_any_bytes_parses_or_raises_its_one_line_error(raw):
    try:
        strict_json.loads_bounded(raw, "x")
    except strict_json.JsonInputError as exc:
        assert "\n" not in str(exc)


def test_fleet_arguments_and_fleet_document_are_bounded(tmp_path, capsys):
    from tunnel_sim.cli import main

    code, err = _run_main(main, ["fleet", "--seeds", "1:2", "--speeds", "38:50:1e-12", "--out", str(tmp_path / "f")],
                          capsys)
    assert code == 2 and len(err) == 1 and "more than the 1000 allowed" in err[0], err
    from analysis.fleet.document import load_fleet
    from analysis.inputs.recording import AnalysisInputError

    deep = tmp_path / "fleet.json"
    deep.write_text("[" * 100_000 + "]" * 100_000, encoding="utf-8")
    with pytest.raises(AnalysisInputError, match="nested 100000 deep"):
        load_fleet(deep)


@pytest.mark.parametrize("argv", [["console", "--duration", "inf"], ["cmd", "start", "--timeout", "nan"],
                                  ["run", "--wait-subscriber=-1"]])
def test_wall_clock_arguments_of_the_rig_commands_are_bounded(argv, capsys):
    from tunnel_sim.cli import main

    code, err = _run_main(main, argv, capsys)
    assert code == 2 and len(err) == 1 and ("not a finite number" in err[0] or "outside the allowed range" in err[0])
