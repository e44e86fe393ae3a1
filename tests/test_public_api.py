"""The public API: the faces' ``__all__`` are exactly what docs/API.md shows, their namespaces show nothing
else, the page's signatures are the code's, and its quick examples run as written.

docs/API.md, "What public means": the user API is the ``__all__`` of six package faces (``tunnel_sim``,
``daq``, ``analysis``, ``tunnel_sim.client``, ``tunnel_sim.fleet``, ``analysis.fleet``). Both directions
are checked: every name the page imports or shows from a face is in that face's ``__all__``, and each face's
``__all__`` is the page's index row for it, every name of which the sections above the index show. The
module-level rules (an ``__all__`` everywhere, the rest underscored) are ``tests/test_private_names.py``'s.

The examples of docs/API.md that run in seconds (the configuration, modes and V-g, a node and a recorder on
loopback, the sample recording's, the rig client against a node of the test's own) are run as written, the
fixed port 7447 swapped for a free one, and their comments' numbers and messages checked. The campaign and
the fleet take minutes: their calls are bound to the code's signatures here without running, and the
campaign runs from ``examples/`` (``tests/test_examples.py``, marked slow); the fleet block is run by no test.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import importlib.util
import inspect
import json
import os
import pkgutil
import re
import socket
import subprocess
import sys
import threading
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
API = (ROOT / "docs" / "API.md").read_text(encoding="utf-8")
BODY, _, INDEX = API.partition("## Every public name")
PACKAGES = ("analysis", "tunnel_sim", "daq")
FACES = ("tunnel_sim", "tunnel_sim.client", "tunnel_sim.fleet", "daq", "analysis", "analysis.fleet")
PROJECT = ("tunnel_sim", "daq", "analysis", "viewer")


def _index() -> dict[str, list[str]]:
    rows = re.findall(r"^\| `([\w.]+)` \| (.*) \|$", INDEX, flags=re.M)
    return {face: re.findall(r"`(\w+)`", names) for face, names in rows}


def _blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", API, flags=re.S)


def _table_rows(text: str) -> list[list[str]]:
    return [[c.strip() for c in line.strip().strip("|").split(" | ")]
            for line in text.splitlines() if line.startswith("| `")]


# -- the faces and the page's index: the same names --------------------------------------------------------

@pytest.mark.parametrize("package", PACKAGES)
def test_every_exported_name_resolves_and_is_documented(package):
    mod = importlib.import_module(package)
    assert mod.__all__, package
    for name in mod.__all__:
        assert getattr(mod, name) is not None, f"{package}.{name}"
        assert re.search(rf"\b{re.escape(name)}\b", BODY), f"{package}.{name} is exported but not in docs/API.md"
    with pytest.raises(AttributeError):
        mod.no_such_name  # noqa: B018


def test_the_index_is_each_faces_all():
    index = _index()
    assert sorted(index) == sorted(FACES), "docs/API.md's index lists exactly the six user faces"
    for face in FACES:
        exported = importlib.import_module(face).__all__
        assert len(set(exported)) == len(exported), f"{face}.__all__ repeats a name"
        assert sorted(index[face]) == sorted(exported), (
            f"{face}: index only {sorted(set(index[face]) - set(exported))}, "
            f"__all__ only {sorted(set(exported) - set(index[face]))}")


def test_every_public_name_is_shown_above_the_index():
    # in a table's first column (as face.name or bare), or at least named in the text of its section
    first_cells: set[str] = set()
    for cells in _table_rows(BODY):
        first_cells |= set(re.findall(r"`([\w.]+)`", cells[0]))
    for face in FACES:
        for name in importlib.import_module(face).__all__:
            shown = f"{face}.{name}" in first_cells or name in first_cells
            assert shown or re.search(rf"`[^`\n]*\b{name}\b[^`\n]*`", BODY), f"{face}.{name} is not on the page"


def _project_references() -> list[tuple[str, str]]:
    """(what, dotted reference) for every project name the page's code imports and its text names."""
    refs: list[tuple[str, str]] = []
    for code in _blocks():
        for node in ast.walk(ast.parse(code)):
            if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in PROJECT:
                refs += [("import", f"{node.module}.{a.name}") for a in node.names]
            elif isinstance(node, ast.Import):
                refs += [("import", a.name) for a in node.names if a.name.split(".")[0] in PROJECT]
    for ref in re.findall(r"`([^`\n]+)`", BODY):
        refs += [("text", m) for m in re.findall(r"(?<![\w./])((?:tunnel_sim|daq|analysis)(?:\.\w+)+)", ref)]
    return refs


def test_every_name_the_page_imports_or_shows_from_a_face_is_in_its_all():
    refs = _project_references()
    assert len(refs) > 80, refs
    for what, dotted in refs:
        parts = dotted.split(".")
        path, obj = parts[0], importlib.import_module(parts[0])
        for part in parts[1:]:
            if isinstance(obj, types.ModuleType):
                sub = f"{path}.{part}"
                if hasattr(obj, "__path__") and importlib.util.find_spec(sub) is not None:  # a subpackage
                    path, obj = sub, importlib.import_module(sub)
                    continue
                assert part in obj.__all__, f"docs/API.md {what}s {dotted}: {part} is not in {path}.__all__"
                assert what != "import" or path in FACES, f"docs/API.md imports {dotted} from {path}, not a face"
            assert hasattr(obj, part), f"docs/API.md names {dotted}: no {part}"
            path, obj = f"{path}.{part}", getattr(obj, part)


def _all_packages() -> list[str]:
    names = []
    for top in PROJECT:
        package = importlib.import_module(top)
        names.append(top)
        names += [m.name for m in pkgutil.walk_packages(package.__path__, f"{top}.") if m.ispkg]
    return names


def test_the_faces_namespaces_show_nothing_public_beyond_all_and_their_subpackages():
    for name in _all_packages():
        face = importlib.import_module(name)
        for public in face.__all__:
            getattr(face, public)  # load the lazy ones: what they import must not leak either
        stray = [n for n, v in vars(face).items()
                 if not n.startswith("_") and n not in face.__all__ and not isinstance(v, types.ModuleType)]
        assert not stray, f"{name} shows {stray} beyond its __all__"
        stray_dir = [n for n in dir(face) if not n.startswith("_") and n not in face.__all__
                     and not isinstance(getattr(face, n), types.ModuleType)]
        assert not stray_dir, f"dir({name}) shows {stray_dir}"


def test_the_examples_import_only_from_the_faces():
    for path in sorted((ROOT / "examples").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in PROJECT:
                assert node.module in FACES, f"{path.name}: from {node.module} import (not a face)"
                exported = importlib.import_module(node.module).__all__
                assert all(a.name in exported for a in node.names), f"{path.name}: from {node.module} import"
            elif isinstance(node, ast.Import):
                for a in node.names:
                    assert a.name.split(".")[0] not in PROJECT or a.name in FACES, f"{path.name}: import {a.name}"


# -- the page's signatures are the code's ------------------------------------------------------------------

def _split_top(text: str) -> list[str]:
    out, depth, current = [], 0, ""
    for ch in text:
        depth += ch in "([{"
        depth -= ch in ")]}"
        if ch == "," and depth == 0:
            out.append(current.strip())
            current = ""
        else:
            current += ch
    return out + ([current.strip()] if current.strip() else [])


def _resolve(name: str) -> object:
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        if ".".join(parts[:i]) in FACES:
            obj: object = importlib.import_module(".".join(parts[:i]))
            for part in parts[i:]:
                obj = getattr(obj, part)
            return obj
    face = next(f for f in FACES if parts[0] in importlib.import_module(f).__all__)  # a bare name
    obj = importlib.import_module(face)
    for part in parts:
        obj = getattr(obj, part)
    return obj


_PARAM = re.compile(r"^(\*{0,2})(\w+)\s*(?:\([\w ,]*\))?\s*(?::\s*[\w.\[\]| ]+)?\s*(?:=\s*(.+))?$")


def _default_of(obj: object, p: inspect.Parameter) -> object:
    if dataclasses.is_dataclass(obj) and repr(p.default) == "<factory>":
        return next(f for f in dataclasses.fields(obj) if f.name == p.name).default_factory()  # type: ignore[misc]
    return p.default


def _default_matches(text: str, real: object) -> bool:
    text = text.strip()
    if text in ("...", "(...)"):
        return real is not inspect.Parameter.empty
    try:
        value = ast.literal_eval(text)
    except (ValueError, SyntaxError):
        call = re.match(r"^(\w+)\(\)$", text)
        return type(real).__name__ == call.group(1) if call else getattr(real, "__name__", None) == text
    if isinstance(value, (list, tuple)) and isinstance(real, (list, tuple)):
        return tuple(value) == tuple(real)
    return type(value) is not bool and value == real or value is real


def _signature_errors(obj: object, params_text: str, where: str) -> list[str]:
    sig = inspect.signature(obj)  # type: ignore[arg-type]
    real = [p for p in sig.parameters.values() if p.name != "self"]
    names = [p.name for p in real]
    listed = _split_top(params_text)
    more = bool(listed) and listed[-1] == "..."
    listed = listed[:-1] if more else listed
    errors, seen, position, keyword_only = [], set(), 0, False
    for item in listed:
        if item == "*":
            keyword_only = True
            continue
        m = _PARAM.match(item)
        if m is None:  # a value shown in a positional slot (`Recorder(session, RecorderOptions(...))`)
            if position < len(real):
                seen.add(real[position].name)
                position += 1
            continue
        stars, name, default = m.groups()
        if stars == "**":
            if not any(p.kind is p.VAR_KEYWORD for p in real):
                errors.append(f"{where}: **{name}, but the code takes no keyword arguments")
            continue
        if name not in names:
            errors.append(f"{where}: no parameter {name!r} (the code has {names})")
            continue
        i = names.index(name)
        if i < position:
            errors.append(f"{where}: {name!r} out of order")
        position, p = i + 1, real[i]
        seen.add(name)
        if keyword_only and p.kind is not p.KEYWORD_ONLY:
            errors.append(f"{where}: {name!r} is shown keyword-only and is not")
        if default is not None and not _default_matches(default, _default_of(obj, p)):
            errors.append(f"{where}: {name}={default}, the code's default is {_default_of(obj, p)!r}")
    if not listed and not more:  # `SimConfig()`: a call with every default
        return errors + [f"{where}: {p.name} has no default" for p in real if p.default is p.empty
                         and p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)]
    missing = [p.name for p in real if p.name not in seen and p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)
               and (p.default is p.empty or not more)]
    if missing:
        errors.append(f"{where}: {missing} not shown" + ("" if more else " (or end the list with ...)"))
    return errors


def _exported(name: str) -> bool:
    return any(name in importlib.import_module(face).__all__ for face in FACES)


def _call_of(span: str) -> tuple[str, str] | None:
    """``"name(a, b=(1, 2)) -> X"`` -> ("name", "a, b=(1, 2)"); None if the span is not one call."""
    m = re.match(r"^([\w.]*)\(", span)
    if m is None:
        return None
    depth, i = 1, m.end()
    while depth and i < len(span):
        depth += {"(": 1, ")": -1}.get(span[i], 0)
        i += 1
    rest = span[i:]
    return (m.group(1), span[m.end():i - 1]) if depth == 0 and (not rest or rest.startswith(" -> ")) else None


def _page_signatures() -> list[tuple[object, str, str]]:
    """(callable, parameter text, where) of every call shown in a table row of the page: the row's own
    names, the face names called inside it (``RecorderOptions(...)`` in ``Recorder``'s) and, on a class's row,
    its methods (``.run(run_id=None, rig=None)``)."""
    out: list[tuple[object, str, str]] = []
    for cells in _table_rows(BODY):
        if len(cells) < 2:
            continue
        names = re.findall(r"`([\w.]+)`", cells[0])
        text = " | ".join(cells[1:])
        spans = re.findall(r"`([^`]+)`", text)
        calls = [c for c in map(_call_of, spans) if c is not None]
        n_unnamed, k_unnamed = sum(not fn for fn, _ in calls), 0
        for fn, params in calls:
            if fn.startswith("."):
                owner = _resolve(names[0])
                if inspect.isclass(owner):
                    out.append((getattr(owner, fn[1:]), params, f"{names[0]}{fn}"))
                continue
            if fn:
                target = next((n for n in names if n.split(".")[-1] == fn), None)
                if target is None and _exported(fn):
                    target = fn
            else:  # `(cfg) -> dict`, `(cfg) -> str`: the row's names in order
                target = names[k_unnamed] if n_unnamed == len(names) else None
                k_unnamed += 1
            if target is not None:
                out.append((_resolve(target), params, target))
        for span in spans:  # face calls nested in a call: `Recorder(session, RecorderOptions(out, ...))`
            for m in re.finditer(r"(?<=[(, ])([A-Z]\w+)\(", span):
                if _exported(m.group(1)) and not span.startswith(m.group(1) + "("):
                    depth, i = 1, m.end()
                    while depth and i < len(span):
                        depth += {"(": 1, ")": -1}.get(span[i], 0)
                        i += 1
                    out.append((_resolve(m.group(1)), span[m.end():i - 1], m.group(1)))
    return out


def test_every_signature_on_the_page_is_the_codes():
    signatures = _page_signatures()
    assert len(signatures) >= 65, [w for _, _, w in signatures]
    errors: list[str] = []
    for obj, params, where in signatures:
        errors += _signature_errors(obj, params, where)
    # the client's methods (their own table) and constructor
    from tunnel_sim.client import Tunnel
    section = BODY.split("## Driving the rig from Python")[1]
    methods = [c for cells in _table_rows(section) for c in re.findall(r"`(\w+)\((.*?)\)`", cells[0])]
    assert len(methods) >= 13
    for method, params in methods:
        errors += _signature_errors(getattr(Tunnel, method), params, f"Tunnel.{method}")
    (ctor,) = re.findall(r"^- `Tunnel\((.*?)\)`", section, flags=re.M)
    errors += _signature_errors(Tunnel, ctor.replace("connect=...", "connect").replace("rig=...", "rig"), "Tunnel")
    assert not errors, "\n".join(errors)


def _has_attribute(cls: type, attr: str) -> bool:
    if hasattr(cls, attr) or (dataclasses.is_dataclass(cls) and attr in {f.name for f in dataclasses.fields(cls)}):
        return True
    source = inspect.getsource(cls)  # an instance attribute set in __init__ or annotated in the class body
    return re.search(rf"self\.{attr}\s*[:=]|^\s+{attr}\s*:", source, flags=re.M) is not None


def _returned_class(fn: object) -> type | None:
    annotation = inspect.signature(fn).return_annotation  # type: ignore[arg-type]
    m = re.match(r"^(?:list\[)?(\w+)\]?$", annotation if isinstance(annotation, str) else annotation.__name__)
    if m is None:
        return None
    module = sys.modules[fn.__module__]  # type: ignore[attr-defined]
    found = getattr(module, m.group(1), None)
    if found is None:  # imported for annotations only
        imported = re.search(rf"from ([\w.]+) import [^\n]*\b{m.group(1)}\b", inspect.getsource(module))
        found = getattr(importlib.import_module(imported.group(1)), m.group(1)) if imported else None
    return found if inspect.isclass(found) and found.__module__ != "builtins" else None


def test_every_field_a_dataclass_row_lists_is_the_codes():
    # "frozen dataclass: `a`, `..._b`, `c=3.0`": fields of that name (or ending so), defaults as the code's
    rows = [cells for cells in _table_rows(BODY) if len(cells) > 1 and cells[1].startswith("frozen dataclass:")]
    assert len(rows) >= 2
    for cells in rows:
        cls = _resolve(re.findall(r"`([\w.]+)`", cells[0])[0])
        assert dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen, cells[0]  # type: ignore[union-attr]
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for span in re.findall(r"`([^`]+)`", cells[1].split(":", 1)[1]):
            name, _, default = span.partition("=")
            matching = [f for f in fields if f == name or (name.startswith("...") and f.endswith(name[3:]))]
            assert matching, f"{cells[0]}: no field {name!r}"
            if default:
                assert ast.literal_eval(default) == fields[name].default, f"{cells[0]}: {span}"


def test_every_attribute_the_page_lists_exists():
    # `.name` in a row: an attribute of the row's class(es), or of the class its function returns
    checked = 0
    for cells in _table_rows(BODY):
        names = re.findall(r"`([\w.]+)`", cells[0])
        owners = [o for o in map(_resolve, names) if inspect.isclass(o)]
        if not owners and names and callable(_resolve(names[0])):
            owners = [c for c in [_returned_class(_resolve(names[0]))] if c is not None]
        text = re.sub(r"`[^`]*?\.\w+\(", "`", " ".join(cells[1:]))  # not the calls (checked above)
        for attr in dict.fromkeys(re.findall(r"(?<![\w.)\]])\.(\w+)", text)):
            if owners:
                assert any(_has_attribute(o, attr) for o in owners), f"{names}: no attribute {attr!r}"
                checked += 1
    assert checked >= 60, checked


def test_the_signature_check_catches_a_wrong_page():
    def f(a, b=2, *, c=None, **options):
        return a

    assert _signature_errors(f, "a, b=2, *, c=None, **options", "f") == []
    assert _signature_errors(f, "a, ...", "f") == []
    assert any("no parameter 'x'" in e for e in _signature_errors(f, "a, x=1, ...", "f"))
    assert any("b=3" in e for e in _signature_errors(f, "a, b=3, ...", "f"))
    assert any("['c'] not shown" in e for e in _signature_errors(f, "a, b=2, **options", "f"))
    assert any("out of order" in e for e in _signature_errors(f, "b=2, a, c=None", "f"))
    assert any("keyword-only" in e for e in _signature_errors(f, "a, *, b=2, c=None", "f"))
    assert any("a has no default" in e for e in _signature_errors(f, "", "f"))


# -- the page's examples ----------------------------------------------------------------------------------

def test_importing_the_packages_loads_nothing_heavy():
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    code = ("import analysis, tunnel_sim, daq, json, sys\n"
            "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    loaded = set(json.loads(out.stdout))
    assert not loaded & {"numpy", "scipy", "matplotlib", "zenoh", "google", "numba", "pandas"}, loaded


def test_the_api_page_examples_on_the_sample_recording_run(monkeypatch):
    monkeypatch.chdir(ROOT)
    ran = 0
    for code in _blocks():
        if "recordings/samples/alpha0-onset" in code:
            exec(compile(code, "docs/API.md", "exec"), {"__name__": "api_example"})
            ran += 1
    assert ran >= 2


def _block(first_import: str) -> str:
    (code,) = [b for b in _blocks() if first_import in b.splitlines()[:3]]
    return code


def test_the_configuration_example_prints_the_toml_every_command_reads(capsys):
    import tomllib

    from tunnel_sim import SimConfig, config_from_dict

    ns: dict = {"__name__": "api_example"}
    exec(compile(_block("from tunnel_sim import SimConfig, dump_toml"), "docs/API.md", "exec"), ns)
    assert ns["quiet"].tunnel.turbulence.intensity == 0.002 != SimConfig().tunnel.turbulence.intensity
    assert config_from_dict(tomllib.loads(capsys.readouterr().out)) == ns["quiet"]  # the TOML reads back


def test_the_modes_example_gives_the_numbers_its_comment_states(capsys):
    ns: dict = {"__name__": "api_example"}
    code = _block("from tunnel_sim import SimConfig, build_setup, flutter_record, root_sweep, simulate_lco")
    exec(compile(code, "docs/API.md", "exec"), ns)
    speed, frequency = map(float, re.search(r"# ([\d.]+) m/s, ([\d.]+) Hz", code).groups())
    assert abs(ns["f"].flutter_speed_mps - speed) < 0.05 and abs(ns["f"].flutter_frequency_hz - frequency) < 0.05
    assert ns["sweep"].damping_ratio.shape == (51, ns["setup"].structure.frequencies_hz.size)
    amplitude_over_h, frequency_hz = map(float, capsys.readouterr().out.split())
    assert amplitude_over_h > 1.0 and abs(frequency_hz - frequency) < 0.15 * frequency  # an LCO above flutter


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_node_and_recorder_example_records_the_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = _block("import threading")
    assert '"tcp/127.0.0.1:7447"' in code
    code = code.replace('"tcp/127.0.0.1:7447"', f'"tcp/127.0.0.1:{_free_tcp_port()}"')
    exec(compile(code, "docs/API.md", "exec"), {"__name__": "api_example"})
    from daq import describe

    info = describe(tmp_path / "run.mcap")
    assert info["summary"]["end_reason"] == "run ended" and len(info["runs"]) == 1
    (accelerometer,) = [c for c in info["channels"] if c["topic"] == "vwt/default/sensor/accelerometer"]
    assert accelerometer["samples"] == 4 * 2000  # the example's duration_s=4.0 at the DAQ's 2 kHz


def test_the_client_example_drives_a_node_and_is_refused_as_its_comment_says(capsys):
    from daq import open_session, zenoh_config
    from tunnel_sim import RigSimulation, SimConfig, TunnelNode, build_setup

    code = _block("from tunnel_sim.client import NoReply, Refused, Tunnel")
    endpoint = f"tcp/127.0.0.1:{_free_tcp_port()}"
    session = open_session(zenoh_config(listen=[endpoint]))
    node = TunnelNode(session, RigSimulation(build_setup(SimConfig()), seed=1, aero_model="rom"), rig="default")
    thread = threading.Thread(target=node.run, daemon=True)
    thread.start()
    try:
        assert '"tcp/127.0.0.1:7447"' in code
        exec(compile(code.replace('"tcp/127.0.0.1:7447"', f'"{endpoint}"'), "docs/API.md", "exec"),
             {"__name__": "api_example"})
    finally:
        node.stop_requested.set()
        thread.join(30)
        node.close()
        session.close()
    (said,) = re.findall(r"print\(exc\.interlock, exc\.kind, exc\)\s+# (.*?)\.\.\.", code)
    assert capsys.readouterr().out.startswith(said), said


def test_every_call_of_a_face_name_in_the_examples_binds_to_its_signature():
    # the slow examples (campaign, fleet) are not run here: their calls must at least fit the code
    bound = 0
    for code in _blocks():
        tree = ast.parse(code)
        imported = {a.asname or a.name: f"{n.module}.{a.name}" for n in ast.walk(tree)
                    if isinstance(n, ast.ImportFrom) and n.module in FACES for a in n.names}
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in imported:
                target = _resolve(imported[node.func.id])
                if not callable(target) or any(isinstance(a, ast.Starred) for a in node.args):
                    continue
                keywords = {k.arg: None for k in node.keywords if k.arg is not None}
                try:
                    inspect.signature(target).bind(*[None] * len(node.args), **keywords)  # type: ignore[arg-type]
                except TypeError as exc:
                    raise AssertionError(f"docs/API.md: {ast.unparse(node)[:120]}: {exc}") from None
                bound += 1
    assert bound >= 25, bound
