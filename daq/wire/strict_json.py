"""Strict JSON for every file and ``--json`` print of the project.

Python's :mod:`json` writes ``NaN``, ``Infinity`` and ``-Infinity`` by default; those tokens are not JSON
(RFC 8259) and parsers in other languages reject them. :func:`to_jsonable` turns numpy scalars and arrays,
dataclasses, tuples, sets and paths into plain JSON values and every non-finite float into ``None``
(``null``); :func:`dumps` and :func:`dump` serialise with ``allow_nan=False`` after that, so a missed case
raises instead of writing an invalid token. A ``null`` that stands for "no value" must come with a
``status`` (or ``reason``) field in the same object saying why: that is the writer's job.

Reading: every JSON file the product reads (calibration, flutter onset, theory, the node's script) goes
through :func:`load_file` / :func:`loads_bounded`: at most :data:`MAX_FILE_BYTES` (default) of UTF-8, nested
at most :data:`MAX_DEPTH` deep, no ``NaN``/``Infinity`` tokens. Anything else raises :class:`JsonInputError`,
a one-line message naming the file, never a ``RecursionError`` or ``MemoryError``. A FIFO or a device at the
path is refused without being opened for reading (it could block or never end).

Bottom layer: standard library and numpy only.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import stat
from pathlib import PurePath
from typing import IO, Any

import numpy as np

__all__ = [
    "to_jsonable",
    "dumps",
    "dump",
    "JsonInputError",
    "MAX_FILE_BYTES",
    "MAX_DEPTH",
    "loads_bounded",
    "read_regular_file",
    "load_file",
    "loads",
    "DuplicateKeyError",
    "unique_object_pairs",
]

MAX_FILE_BYTES = 16 * 1024 * 1024
"""Default bound on a JSON file read, bytes (the product's largest, a theory data set, is ~100 kB)."""

MAX_DEPTH = 64
"""Default bound on the nesting of arrays and objects of a JSON document read (the product's use 5 at most)."""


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


class JsonInputError(ValueError):
    """A JSON input that is not read: too large, too deep, not strict JSON, not a regular file (one line)."""


_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"', re.DOTALL)


def _max_depth(raw: bytes) -> int:
    """Deepest nesting of ``[``/``{`` in ``raw`` outside string literals (linear, no recursion)."""
    stripped = np.frombuffer(_STRING.sub(b'""', raw), dtype=np.uint8)
    if stripped.size == 0:
        return 0
    step = (np.isin(stripped, (ord("["), ord("{"))).astype(np.int64)
            - np.isin(stripped, (ord("]"), ord("}"))).astype(np.int64))
    return int(np.cumsum(step).max(initial=0))


def loads_bounded(raw: bytes | str, origin: str, max_bytes: int = MAX_FILE_BYTES, max_depth: int = MAX_DEPTH,
                  strict: bool = True) -> Any:
    """Parse strict JSON of bounded size and nesting.

    Parameters
    ----------
    raw : bytes or str
        The document (bytes are decoded as UTF-8).
    origin : str
        What it is, for the message (e.g. ``"cal.json: calibration file"``).
    max_bytes, max_depth : int
        Bounds on the size (bytes) and on the nesting depth.
    strict : bool
        Refuse ``NaN``/``Infinity`` (default); False reads them as floats (files of older versions).

    Raises
    ------
    JsonInputError
        ``"<origin>: ..."`` saying what is wrong (one line).
    """
    data = raw.encode("utf-8", "surrogatepass") if isinstance(raw, str) else bytes(raw)
    if len(data) > max_bytes:
        raise JsonInputError(f"{origin}: {len(data)} bytes, more than the {max_bytes} allowed")
    depth = _max_depth(data)
    if depth > max_depth:
        raise JsonInputError(f"{origin}: nested {depth} deep, more than the {max_depth} allowed")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise JsonInputError(f"{origin}: not UTF-8 text (byte {exc.start})") from None
    try:
        if strict:  # no NaN/Infinity, no key twice in an object (as :func:`loads`)
            return json.loads(text, object_pairs_hook=unique_object_pairs, parse_constant=_refuse_constant)
        return json.loads(text)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError is a ValueError
        line = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise JsonInputError(f"{origin}: not valid JSON: {line[:200]}") from None


def read_regular_file(path: str | os.PathLike[str], origin: str, max_bytes: int) -> bytes:
    """The bytes of ``path`` if it is a regular file of at most ``max_bytes``.

    The file type and size are checked on the open descriptor (opened with ``O_NONBLOCK``, so a FIFO
    cannot block the caller), and at most ``max_bytes + 1`` bytes are read, so a file that grows meanwhile
    or a device that never ends is refused too.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    JsonInputError
        If it is not a regular file, is too large or cannot be read (the message starts with ``origin``).
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(os.fspath(path), flags)
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise JsonInputError(f"{origin}: cannot open it ({exc.strerror or exc})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise JsonInputError(f"{origin}: not a regular file (a FIFO, device, socket or directory)")
        if st.st_size > max_bytes:
            raise JsonInputError(f"{origin}: {st.st_size} bytes, more than the {max_bytes} allowed")
        chunks = []
        left = max_bytes + 1
        while left > 0:
            chunk = os.read(fd, min(left, 1 << 20))
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
    except OSError as exc:
        raise JsonInputError(f"{origin}: cannot read it ({exc.strerror or exc})") from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > max_bytes:
        raise JsonInputError(f"{origin}: more than the {max_bytes} bytes allowed")
    return data


def load_file(path: str | os.PathLike[str], what: str, max_bytes: int = MAX_FILE_BYTES,
              max_depth: int = MAX_DEPTH, strict: bool = True) -> Any:
    """Strict JSON of a regular file of bounded size and nesting.

    Parameters
    ----------
    path : path
    what : str
        What the file is (``"calibration file"``), for the message ``"<path>: <what>: ..."``.
    max_bytes, max_depth : int
    strict : bool
        See :func:`loads_bounded`.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    JsonInputError
        For anything else (one line naming the file).
    """
    origin = f"{os.fspath(path)}: {what}"
    return loads_bounded(read_regular_file(path, origin, max_bytes), origin, max_bytes, max_depth, strict)
