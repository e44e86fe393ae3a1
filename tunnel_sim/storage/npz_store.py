"""Checksummed ``.npz`` files of precomputed arrays: the on-disk caches' one file format.

A cache file is a trust boundary: it may be truncated, damaged, written by another version or put there by
someone else. Each file carries the key it was written for and a SHA-256 checksum of its arrays;
:func:`read_checked_npz` accepts a file only if it is a regular file (checked on the descriptor, which is
opened with ``O_NONBLOCK``: a FIFO, a device such as ``/dev/zero`` or a directory at the path is refused
without a blocking read) and a plain (pickle-free) ``.npz`` of bounded size whose key and checksum match, and otherwise raises :class:`InvalidCacheFile` naming the reason, so that the caller
recomputes. :func:`write_checked_npz` writes atomically (a temporary file renamed over the old one), so a
concurrent reader sees the old file or the new one, never half of one.

The checksum detects damage, not malice: a file crafted with a consistent checksum passes it, which is why
the users of a file also check what they read (shapes, dtypes, finite values) before trusting it.

Default directory: ``$VWT_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/vwt``, else ``~/.cache/vwt``.
"""

from __future__ import annotations

import hashlib
import os
import stat
import tempfile
import zipfile
from pathlib import Path
from typing import Mapping

import numpy as np

__all__ = ["InvalidCacheFile", "default_cache_dir", "array_checksum", "read_checked_npz", "write_checked_npz"]

_KEY_ENTRY = "cache_key"
_CHECKSUM_ENTRY = "checksum"
_DEFAULT_MAX_BYTES = 256 * 1024 * 1024
"""Largest cache file read, bytes (on disk and decompressed): a bigger one is refused, never loaded."""


class InvalidCacheFile(Exception):
    """A cache file that cannot be trusted; the message says why (unreadable, foreign key, checksum, ...)."""


def default_cache_dir() -> Path:
    """``$VWT_CACHE_DIR``, else ``$XDG_CACHE_HOME/vwt``, else ``~/.cache/vwt`` (empty variables are unset)."""
    env = os.environ.get("VWT_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg and Path(xdg).is_absolute():  # the XDG spec: a relative path is invalid and is ignored
        return Path(xdg) / "vwt"
    return Path.home() / ".cache" / "vwt"


def array_checksum(arrays: Mapping[str, np.ndarray]) -> str:
    """SHA-256 hex digest over the names, dtypes, shapes and bytes of ``arrays`` (in name order)."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def read_checked_npz(path: str | Path, key: str, max_bytes: int = _DEFAULT_MAX_BYTES) -> dict[str, np.ndarray]:
    """The arrays of a cache file written by :func:`write_checked_npz` for ``key``.

    Parameters
    ----------
    path : str or Path
    key : str
        The key the caller expects (the file must have been written for it).
    max_bytes : int
        Upper bound on the file's size and on its arrays' decompressed size, bytes.

    Returns
    -------
    dict of str -> ndarray
        The stored arrays, without the key and checksum entries.

    Raises
    ------
    FileNotFoundError
        If there is no file (not an invalid one: nothing to warn about).
    InvalidCacheFile
        For anything else that makes the file untrustworthy.
    """
    path = Path(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags)  # never blocks: a FIFO without a writer opens at once, and is refused below
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise InvalidCacheFile(f"cannot open it ({exc.strerror or exc})") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise InvalidCacheFile("it is not a regular file (a FIFO, a device, a socket or a directory)")
    with os.fdopen(fd, "rb") as fh:
        if st.st_size > max_bytes:
            raise InvalidCacheFile(f"it is {st.st_size} bytes, more than the {max_bytes} a cache file may have")
        try:
            with zipfile.ZipFile(fh) as zf:
                unpacked = sum(info.file_size for info in zf.infolist())
                if unpacked > max_bytes:
                    raise InvalidCacheFile(f"its arrays unpack to {unpacked} bytes, more than {max_bytes}")
                for info in zf.infolist():
                    _check_member_header(zf, info)
            fh.seek(0)
            with np.load(fh, allow_pickle=False) as data:
                arrays = {name: data[name] for name in data.files}
        except InvalidCacheFile:
            raise
        except Exception as exc:  # not a zip, truncated, a pickled object array, a bad header: all mean "recompute"
            raise InvalidCacheFile(f"it is not a readable .npz file ({type(exc).__name__}: {exc})") from None
    stored_key = arrays.pop(_KEY_ENTRY, None)
    stored_sum = arrays.pop(_CHECKSUM_ENTRY, None)
    if stored_key is None or stored_sum is None or stored_key.shape != () or stored_sum.shape != ():
        raise InvalidCacheFile("it has no key or checksum entry (not a cache file of this program)")
    if str(stored_key) != key:
        raise InvalidCacheFile("it was written for other inputs (its key differs)")
    if str(stored_sum) != array_checksum(arrays):
        raise InvalidCacheFile("its checksum does not match its arrays (damaged)")
    return arrays


def _check_member_header(zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> None:
    """Refuse a ``.npy`` member whose header declares more data than the member holds (no huge allocation)."""
    with zf.open(info) as member:
        version = np.lib.format.read_magic(member)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(member)
        elif version == (2, 0):
            shape, _, dtype = np.lib.format.read_array_header_2_0(member)
        else:
            raise InvalidCacheFile(f"array {info.filename} has an unsupported .npy version {version}")
    nbytes = int(np.prod(shape, dtype=object)) * int(dtype.itemsize)
    if nbytes > info.file_size:
        raise InvalidCacheFile(f"array {info.filename} declares {nbytes} bytes in a {info.file_size}-byte entry")


def write_checked_npz(path: str | Path, key: str, arrays: Mapping[str, np.ndarray]) -> None:
    """Write ``arrays`` with ``key`` and their checksum to ``path`` atomically (parent directories created).

    Raises
    ------
    OSError
        If the directory or the file cannot be written (the old file, if any, is then left as it was).
    ValueError
        If an array name is one of the reserved entries.
    """
    if _KEY_ENTRY in arrays or _CHECKSUM_ENTRY in arrays:
        raise ValueError(f"array names {_KEY_ENTRY!r} and {_CHECKSUM_ENTRY!r} are reserved")
    path = Path(path)
    out = dict(arrays)
    out[_KEY_ENTRY] = np.array(key)
    out[_CHECKSUM_ENTRY] = np.array(array_checksum(arrays))
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix=".tmp.npz")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **out)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
