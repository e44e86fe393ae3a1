"""Package faces whose names load on first use (PEP 562), shared by every face of the project.

A face (``daq.wire``, ``tunnel_sim.aeroelastic``, ...) lists its public names and the submodule that defines
each; :func:`lazy_face` returns the module-level ``__getattr__`` and ``__dir__`` that import the submodule the
first time one of its names is read and keep the value in the package's namespace. Importing one light module
of a package (``daq.wire.session``) then does not load the heavy ones (protobuf, numba, scipy).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, MutableMapping
from typing import Any

__all__ = ["lazy_face"]


def lazy_face(namespace: MutableMapping[str, Any], module_of: Mapping[str, str]
              ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for a package face.

    Parameters
    ----------
    namespace : dict
        The package's ``globals()`` (its ``__name__`` and ``__all__`` are read from it).
    module_of : Mapping[str, str]
        Public name -> the submodule that defines it, relative to the package (``"model.system"``).

    Returns
    -------
    (getattr, dir) : the two module-level functions, to be bound as ``__getattr__, __dir__ = lazy_face(...)``.
    """
    package = namespace["__name__"]

    def __getattr__(name: str) -> Any:
        module = module_of.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(namespace.get("__all__", ())))

    return __getattr__, __dir__
