"""On-disk cache of the aerodynamic ROM (Hall's eigenmode model), for the command lines and the campaign.

Building the ROM is a dense eigen-decomposition of the vortex system's propagator (645 states with left and
right eigenvectors on the paper's lattice): about 0.4 s of CPU on an idle machine and over a second on a
loaded one, in every process that uses the ROM (``tunnel-sim flutter`` brackets the full lattice with it).
The result depends only on its inputs, so it is stored once as ``<cache_dir>/rom-<key>.npz``.

The key is a SHA-256 over everything that determines the ROM: the bytes, dtypes and shapes of the arrays
:func:`tunnel_sim.aero.rom.build_rom` reads (the propagator P, the input and load matrices R, L1, L0 and the
quasi-static response G_s; the planform, the lattice resolution and the wake length act only through them),
the configuration values it takes (``aero.rom_modes``, ``aero.rom_static_correction``,
``aero.wake_relaxation``), the source code of the modules that compute it, the numpy and scipy versions
and this file format's version. A hit is therefore bit-for-bit the ROM a fresh computation gives.

The file is an input from outside the program: it is read through :func:`tunnel_sim.storage.npz_store.read_checked_npz`
(bounded size, no pickles, key and checksum) and its arrays are checked against the vortex system
(:meth:`tunnel_sim.aero.rom.EigenROM.from_arrays`). Anything wrong is logged as a warning and the ROM is
recomputed and rewritten; a cache directory that cannot be written only costs the next process the
computation.

Set ``VWT_ROM_CACHE=off`` (or ``0``, ``false``, ``no``) to compute the ROM every time and write nothing.
The directory is :func:`tunnel_sim.storage.npz_store.default_cache_dir` (``$VWT_CACHE_DIR``, else
``$XDG_CACHE_HOME/vwt``, else ``~/.cache/vwt``).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path
from typing import Callable

import numpy as np
import scipy

import tunnel_sim.aero.eigen as _eigen_module
import tunnel_sim.aero.rom as _rom_module
from tunnel_sim.aero.rom import EigenROM
from tunnel_sim.aero.uvlm import DiscreteVortexSystem
from tunnel_sim.storage.npz_store import InvalidCacheFile, default_cache_dir, read_checked_npz, write_checked_npz

__all__ = ["FORMAT_VERSION", "DISABLE_VARIABLE", "RomDiskCache", "rom_cache_key", "rom_source_from_environment"]

FORMAT_VERSION = 1
"""Version of the cache file's layout; raise it when :meth:`EigenROM.to_arrays` changes meaning."""

DISABLE_VARIABLE = "VWT_ROM_CACHE"
"""Environment variable: ``off``, ``0``, ``false`` or ``no`` disables the cache."""

_log = logging.getLogger(__name__)


def _code_digest() -> str:
    """SHA-256 over the source of the modules that turn the vortex system into the ROM."""
    h = hashlib.sha256()
    for module in (_eigen_module, _rom_module):
        path = Path(str(module.__file__))
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def rom_cache_key(system: DiscreteVortexSystem, n_modes: int, static_correction: bool) -> str:
    """SHA-256 hex key of everything that determines the ROM of ``system`` with Ra = ``n_modes``.

    Parameters
    ----------
    system : DiscreteVortexSystem
    n_modes : int
        Ra, aerodynamic eigenmodes kept.
    static_correction : bool
        Hall's quasi-static correction.
    """
    h = hashlib.sha256()
    header = {
        "format": FORMAT_VERSION,
        "n_modes": int(n_modes),
        "static_correction": bool(static_correction),
        "wake_relaxation": float(system.wake_relaxation).hex(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "code": _code_digest(),
    }
    h.update(json.dumps(header, sort_keys=True).encode())
    arrays = {"P": system.P, "R": system.R, "L1": system.L1, "L0": system.L0, "G_s": system.steady_matrix}
    for name, a in arrays.items():
        a = np.ascontiguousarray(a)
        h.update(f"{name} {a.dtype.str} {a.shape}".encode())
        h.update(a.data)
    return h.hexdigest()


class RomDiskCache:
    """A :class:`tunnel_sim.aeroelastic.options.build.RomSource` backed by ``rom-<key>.npz`` files in a directory.

    Parameters
    ----------
    directory : str or Path, optional
        Cache directory (default :func:`tunnel_sim.storage.npz_store.default_cache_dir`, read when the cache is used).
    """

    def __init__(self, directory: str | Path | None = None) -> None:
        self._directory = None if directory is None else Path(directory)

    @property
    def directory(self) -> Path:
        return default_cache_dir() if self._directory is None else self._directory

    def path_for(self, key: str) -> Path:
        """The cache file of ``key``."""
        return self.directory / f"rom-{key[:32]}.npz"

    def __call__(self, system: DiscreteVortexSystem, n_modes: int, static_correction: bool,
                 compute: Callable[[], EigenROM]) -> EigenROM:
        """The ROM from its cache file when that is valid, else ``compute()`` (and the file written).

        Parameters
        ----------
        system : DiscreteVortexSystem
        n_modes : int
        static_correction : bool
        compute : callable() -> EigenROM
            The pure construction of this ROM (:func:`tunnel_sim.aero.rom.build_rom` of ``system``).
        """
        key = rom_cache_key(system, n_modes, static_correction)
        path = self.path_for(key)
        rom = self._read(path, key, system, static_correction)
        if rom is not None:
            return rom
        rom = compute()
        try:
            write_checked_npz(path, key, rom.to_arrays())
        except OSError as exc:
            _log.warning("tunnel-sim: cannot write the ROM cache file %s (%s); the next run recomputes it "
                         "(%s=off skips the cache)", path, exc.strerror or exc, DISABLE_VARIABLE)
        return rom

    @staticmethod
    def _read(path: Path, key: str, system: DiscreteVortexSystem, static_correction: bool) -> EigenROM | None:
        """The cached ROM, None when there is no file, None with a warning when the file is not trustworthy."""
        try:
            arrays = read_checked_npz(path, key)
            rom = EigenROM.from_arrays(arrays, system.n_state, system.n_plate)
            if rom.static_correction != bool(static_correction):
                raise InvalidCacheFile("it holds the ROM of the other static-correction setting")
        except FileNotFoundError:
            return None
        except (InvalidCacheFile, ValueError) as exc:
            _log.warning("tunnel-sim: ignoring the ROM cache file %s: %s; recomputing it", path, exc)
            return None
        return rom


def rom_source_from_environment(directory: str | Path | None = None) -> RomDiskCache | None:
    """The ROM cache the command lines use: None (compute every time) when ``VWT_ROM_CACHE`` disables it."""
    if os.environ.get(DISABLE_VARIABLE, "").strip().lower() in ("off", "0", "false", "no"):
        return None
    return RomDiskCache(directory)
