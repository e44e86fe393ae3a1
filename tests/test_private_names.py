"""What "public" means, checked over the whole tree from the source (AST, nothing imported).

docs/API.md ("What public means"): a package face's ``__all__`` is the user API; a module's ``__all__`` is
what the other rooms of the product use; a leading underscore is private to its module (a module whose own
name has one is private to its package). Three rules make that true and keep it so:

1. every module of ``tunnel_sim``, ``daq``, ``analysis`` and ``viewer`` has a literal ``__all__`` of names it
   binds, none of them underscored;
2. every top-level function, class and constant (any name a module binds outside its imports, dunders aside)
   that is not in its module's ``__all__`` has a leading underscore;
3. a project module imports from another project module only what that module's ``__all__`` lists (or one of
   its submodules), and reads no other name through the module object: never an underscored name, never a
   name that merely passes through it, and an underscored module only from inside its own package.

Run as a script (``python tests/test_private_names.py``) it prints every breach, one per line.
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("tunnel_sim", "daq", "analysis", "viewer")


@dataclass(frozen=True)
class _Module:
    name: str           # dotted
    path: Path          # relative to the tree's root
    is_package: bool    # an __init__.py
    tree: ast.Module


def _modules(root: Path) -> dict[str, _Module]:
    out: dict[str, _Module] = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            is_package = parts[-1] == "__init__"
            if is_package:
                parts = parts[:-1]
            tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
            out[".".join(parts)] = _Module(".".join(parts), path.relative_to(root), is_package, tree)
    return out


def _top_level(body: list[ast.stmt]) -> Iterator[ast.stmt]:
    """The module-scope statements, through ``if``/``try``/``with`` blocks (not into functions or classes)."""
    for node in body:
        yield node
        if isinstance(node, ast.If):
            yield from _top_level(node.body)
            yield from _top_level(node.orelse)
        elif isinstance(node, ast.Try):
            yield from _top_level(node.body)
            for handler in node.handlers:
                yield from _top_level(handler.body)
            yield from _top_level(node.orelse)
            yield from _top_level(node.finalbody)
        elif isinstance(node, ast.With):
            yield from _top_level(node.body)


def _target_names(target: ast.expr) -> Iterator[str]:
    if isinstance(target, ast.Name):
        yield target.id
    elif isinstance(target, (ast.Tuple, ast.List)):
        for element in target.elts:
            yield from _target_names(element)
    elif isinstance(target, ast.Starred):
        yield from _target_names(target.value)


def _definitions(module: _Module) -> dict[str, int]:
    """Names the module defines at top level (def, class, assignment; not imports) -> line."""
    out: dict[str, int] = {}
    for node in _top_level(module.tree.body):
        names: list[str] = []
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names = [node.name]
        elif isinstance(node, ast.Assign):
            names = [n for t in node.targets for n in _target_names(t)]
        elif isinstance(node, (ast.AnnAssign, ast.AugAssign)):
            names = list(_target_names(node.target))
        elif sys.version_info >= (3, 12) and isinstance(node, ast.TypeAlias):
            names = list(_target_names(node.name))
        for name in names:
            out.setdefault(name, node.lineno)
    return out


def _imported(module: _Module) -> set[str]:
    """Names the module binds at top level by importing."""
    out: set[str] = set()
    for node in _top_level(module.tree.body):
        if isinstance(node, ast.Import):
            out |= {(a.asname or a.name.split(".")[0]) for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            out |= {(a.asname or a.name) for a in node.names}
    return out


def _all_of(module: _Module) -> list[str] | None:
    """The literal ``__all__`` (list or tuple of strings), or None if there is none or it is not literal."""
    for node in _top_level(module.tree.body):
        value: ast.expr | None = None
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            value = node.value
        elif (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
              and node.target.id == "__all__"):
            value = node.value
        if value is None:
            continue
        if isinstance(value, (ast.List, ast.Tuple)) and all(
                isinstance(e, ast.Constant) and isinstance(e.value, str) for e in value.elts):
            return [e.value for e in value.elts]  # type: ignore[attr-defined]
        return None
    return None


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _private_module_owner(dotted: str) -> str | None:
    """The package inside which ``dotted`` may be imported, if a component of it is underscored."""
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        if _is_private(part):
            return ".".join(parts[:i])
    return None


def _absolute(module: _Module, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = module.name.split(".")
    if not module.is_package:
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _inside(importer: str, package: str) -> bool:
    return importer == package or importer.startswith(package + ".")


def _where(m: _Module, line: int) -> str:
    return f"{m.path}:{line}"


def _definition_breaches(m: _Module, exported: list[str] | None) -> Iterator[str]:
    """Rules 1 and 2 for one module."""
    defined = _definitions(m)
    if exported is None:
        yield f"{_where(m, 1)}: no literal __all__"
        exported = []
    bound = set(defined) | _imported(m)
    for public in exported:
        if _is_private(public):
            yield f"{_where(m, 1)}: __all__ lists the underscored {public}"
        elif public not in bound:
            yield f"{_where(m, 1)}: __all__ lists {public}, which the module does not bind"
    for name, line in defined.items():
        if not name.startswith("_") and name not in exported:
            yield f"{_where(m, line)}: {name} is neither in __all__ nor underscored"


def _import_breaches(m: _Module, modules: dict[str, _Module], alls: dict[str, list[str] | None]) -> Iterator[str]:
    """Rule 3 for one module: every import of a project module, at any depth of the module."""
    for node in ast.walk(m.tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                owner = _private_module_owner(alias.name)
                if owner is not None and alias.name.split(".")[0] in PACKAGES and not _inside(m.name, owner):
                    yield f"{_where(m, node.lineno)}: imports the private module {alias.name}"
            continue
        if not isinstance(node, ast.ImportFrom):
            continue
        source = _absolute(m, node)
        if source.split(".")[0] not in PACKAGES:
            continue
        owner = _private_module_owner(source)
        if owner is not None and not _inside(m.name, owner):
            yield f"{_where(m, node.lineno)}: imports from the private module {source}"
            continue
        if source not in modules or source == m.name:
            continue
        for alias in node.names:
            submodule = f"{source}.{alias.name}"
            if alias.name == "*":
                yield f"{_where(m, node.lineno)}: from {source} import *"
            elif submodule in modules:
                if _is_private(alias.name) and not _inside(m.name, source):
                    yield f"{_where(m, node.lineno)}: imports the private module {submodule}"
            elif alias.name not in (alls[source] or []):
                what = "the underscored" if _is_private(alias.name) else "a name outside __all__:"
                yield f"{_where(m, node.lineno)}: imports {what} {source}.{alias.name}"


def _module_aliases(m: _Module, modules: dict[str, _Module]) -> dict[str, str]:
    """Local name -> project module, for the modules ``m`` imports as a whole (``from daq.wire import keys``,
    ``import tunnel_sim.commands as commands``)."""
    out: dict[str, str] = {}
    for node in ast.walk(m.tree):
        if isinstance(node, ast.ImportFrom):
            source = _absolute(m, node)
            out |= {(a.asname or a.name): f"{source}.{a.name}" for a in node.names if f"{source}.{a.name}" in modules}
        elif isinstance(node, ast.Import):
            out |= {a.asname: a.name for a in node.names if a.asname and a.name in modules}
    return out


def _attribute_breaches(m: _Module, modules: dict[str, _Module], alls: dict[str, list[str] | None]) -> Iterator[str]:
    """Rule 3 through a module object: ``module._name`` or ``module.name`` outside its ``__all__``."""
    aliases = _module_aliases(m, modules)
    for node in ast.walk(m.tree):
        if not (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases):
            continue
        target = aliases[node.value.id]
        if f"{target}.{node.attr}" in modules or _inside(m.name, target) or (
                node.attr.startswith("__") and node.attr.endswith("__")):
            continue
        if node.attr not in (alls[target] or []):
            what = "the underscored" if _is_private(node.attr) else "a name outside __all__:"
            yield f"{_where(m, node.lineno)}: reads {what} {target}.{node.attr}"


def breaches(root: Path = ROOT) -> list[str]:
    """Every breach of the three rules in the tree at ``root``, ``path:line: what``."""
    modules = _modules(root)
    alls = {name: _all_of(m) for name, m in modules.items()}
    out: list[str] = []
    for name, m in modules.items():
        out.extend(_definition_breaches(m, alls[name]))
        out.extend(_import_breaches(m, modules, alls))
        out.extend(_attribute_breaches(m, modules, alls))
    return out


def test_every_module_has_an_all_and_everything_else_is_underscored():
    assert len(_modules(ROOT)) > 200  # the whole tree was read
    found = breaches()
    assert not found, f"{len(found)} breaches of the naming rules:\n" + "\n".join(found)


def test_the_rules_catch_each_kind_of_breach(tmp_path):
    # a small tree with one breach of each kind, and as many names that keep the rules
    files = {
        "daq/__init__.py": '__all__ = ["open"]\nfrom daq.store import open\n',
        "daq/_util.py": '__all__ = ["helper"]\ndef helper(): ...\n',
        "daq/store.py": ('"""Doc."""\nfrom daq._util import helper\nfrom daq import _util\n'
                         '__all__ = ["open", "LIMIT", "_hidden", "missing"]\n'
                         'LIMIT = 3\nSTRAY = 4\n_private = 5\n__version__ = "1"\n'
                         'def open(): ...\ndef public_helper(): ...\nclass Visible: ...\n'
                         'if True:\n    FLAG = 1\n'),
        "daq/sub/__init__.py": "",
        "daq/sub/user.py": ('__all__ = []\nfrom daq.store import _private, STRAY, LIMIT\nfrom daq._util import helper\n'
                            'from daq.store import open as _open\nfrom ..store import Visible\n'
                            'def _f():\n    from daq.store import public_helper\n'
                            'from daq import store\nimport daq.store as st\n'
                            'def _g():\n    return store._private, st.LIMIT, st.STRAY, store.__doc__\n'),
        "tunnel_sim/__init__.py": "__all__: list[str] = []\nimport daq._util\n",
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text, encoding="utf-8")
    found = {line.split(": ", 1)[1] for line in breaches(tmp_path)}
    assert found == {
        "__all__ lists the underscored _hidden",
        "__all__ lists missing, which the module does not bind",
        "STRAY is neither in __all__ nor underscored",
        "public_helper is neither in __all__ nor underscored",
        "Visible is neither in __all__ nor underscored",
        "FLAG is neither in __all__ nor underscored",
        "no literal __all__",                                         # daq/sub/__init__.py
        "imports the underscored daq.store._private",
        "imports a name outside __all__: daq.store.STRAY",
        "imports a name outside __all__: daq.store.Visible",          # relative, resolved
        "imports a name outside __all__: daq.store.public_helper",    # inside a function too
        "imports the private module daq._util",                       # from another package
        "reads the underscored daq.store._private",                   # through the module object
        "reads a name outside __all__: daq.store.STRAY",
    }, found
    # `from daq._util import helper` in daq/store.py and daq/sub/user.py, `from daq import _util`: inside daq,
    # allowed; `import daq._util` from tunnel_sim is not
    assert sum("daq/sub/user.py" in line for line in breaches(tmp_path)) == 6


if __name__ == "__main__":
    for line in breaches():
        print(line)
