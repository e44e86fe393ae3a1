"""Strict JSON for every file and ``--json`` print of the project.

Python's :mod:`json` writes ``NaN``, ``Infinity`` and ``-Infinity`` by default; those tokens are not JSON
(RFC 8259) and parsers in other languages reject them. :func:`to_jsonable` turns numpy scalars and arrays,
dataclasses, tuples, sets and paths into plain JSON values and every non-finite float into ``None``
(``null``); :func:`dumps` and :func:`dump` serialise with ``allow_nan=False`` after that, so a missed case
raises instead of writing an invalid token. A ``null`` that stands for "no value" must come with a
``status`` (or ``reason``) field in the same object saying why: that is the writer's job.

Bottom layer: standard library and numpy only.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import PurePath
from typing import IO, Any

import numpy as np

__all__ = ["to_jsonable", "dumps", "dump"]


def to_jsonable(obj: Any) -> Any:
    """A copy of ``obj`` made only of dict, list, str, int, finite float, bool and None.

    Parameters
    ----------
    obj : Any
        Nested dicts (keys become ``str``), lists, tuples, sets, numpy arrays and scalars, dataclass
        instances (as their fields), paths (as strings) and plain scalars.

    Returns
    -------
    Any
        The same structure with non-finite floats (nan, +-inf, also inside arrays) replaced by ``None``.
        Complex numbers become ``[real, imag]``.
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, (set, frozenset)):
        return [to_jsonable(v) for v in sorted(obj, key=repr)]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, complex):
        return [to_jsonable(obj.real), to_jsonable(obj.imag)]
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, PurePath):
        return str(obj)
    return obj  # anything else: json raises TypeError, as it should


class DuplicateKeyError(ValueError):
    """A JSON object holds a key twice (which value was meant is ambiguous); the message names the key."""


def unique_object_pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """``object_pairs_hook`` for :func:`json.loads` that refuses an object holding a key twice.

    Raises
    ------
    DuplicateKeyError
        Naming the first repeated key.
    """
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise DuplicateKeyError(f"the key {key!r} appears twice in one object")
        out[key] = value
    return out


def _refuse_constant(token: str) -> Any:
    raise ValueError(f"{token} is not JSON (RFC 8259)")


def loads(text: str | bytes) -> Any:
    """Strict ``json.loads``: no ``NaN``/``Infinity`` tokens, no key twice in an object.

    Raises
    ------
    ValueError
        :class:`json.JSONDecodeError` for bad syntax, :class:`DuplicateKeyError` naming a repeated key,
        ``ValueError`` for a non-finite token.
    """
    return json.loads(text, object_pairs_hook=unique_object_pairs, parse_constant=_refuse_constant)


def dumps(obj: Any, **kwargs: Any) -> str:
    """``json.dumps`` of :func:`to_jsonable` (obj) with ``allow_nan=False`` (keyword arguments passed on)."""
    kwargs["allow_nan"] = False
    return json.dumps(to_jsonable(obj), **kwargs)


def dump(obj: Any, fp: IO[str], **kwargs: Any) -> None:
    """``json.dump`` of :func:`to_jsonable` (obj) to a text stream with ``allow_nan=False``."""
    kwargs["allow_nan"] = False
    json.dump(to_jsonable(obj), fp, **kwargs)
