"""Old import paths of modules that moved into rooms: a clear ``ModuleNotFoundError`` naming the new path.

The 2026-12 layout put the flat ``daq/`` modules and ``tunnel_sim/aeroelastic/`` into subpackages
(``docs/ARCHITECTURE.md``). A script that still imports an old path, e.g. ``from daq.reader import
open_recording``, fails at once with ``daq.reader moved to daq.recording.reader`` instead of an anonymous
"No module named": the policy is a named failure, not a silent alias (an alias would give two module objects
for one module, and two places to patch in a test). :func:`install` puts one finder on ``sys.meta_path`` per
table; it is called by ``daq/__init__.py`` and ``tunnel_sim/__init__.py``, so it is in force as soon as the
package is imported.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from importlib.machinery import ModuleSpec
from types import ModuleType

__all__ = ["MovedModuleFinder", "install"]


class MovedModuleFinder:
    """A meta-path finder that refuses the old dotted paths of :attr:`moved`, naming the new one.

    Parameters
    ----------
    moved : Mapping[str, str]
        Old dotted module path -> new dotted module path.
    """

    def __init__(self, moved: Mapping[str, str]) -> None:
        self.moved = dict(moved)

    def find_spec(self, fullname: str, path: Sequence[str] | None = None,
                  target: ModuleType | None = None) -> ModuleSpec | None:
        new = self.moved.get(fullname)
        if new is None:
            return None
        raise ModuleNotFoundError(f"{fullname} moved to {new} (see docs/ARCHITECTURE.md)", name=fullname)


def install(moved: Mapping[str, str]) -> MovedModuleFinder:
    """Put a :class:`MovedModuleFinder` for ``moved`` first on ``sys.meta_path`` (once per table)."""
    for finder in sys.meta_path:
        if isinstance(finder, MovedModuleFinder) and finder.moved == dict(moved):
            return finder
    finder = MovedModuleFinder(moved)
    sys.meta_path.insert(0, finder)
    return finder
