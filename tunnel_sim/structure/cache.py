"""On-disk cache of built structural models.

A model is stored as ``<cache_dir>/structure-<key>.npz`` where the key is a SHA-256 over everything that
determines it: planform, material, mesh settings, number of modes, and the source code of this package
(plus the scikit-fem version). The file also carries a SHA-256 checksum of its arrays
(:mod:`tunnel_sim.storage.npz_store`); a file whose key or checksum does not match, or that cannot be read, is rebuilt
and rewritten (atomically) with a logged warning, never trusted.

Default directory: ``$VWT_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/vwt``, else ``~/.cache/vwt``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
from pathlib import Path

import numpy as np

from tunnel_sim.config import SimConfig
from tunnel_sim.storage.npz_store import InvalidCacheFile, default_cache_dir, read_checked_npz, write_checked_npz
from tunnel_sim.structure.model import ProgressCallback, StructuralModel, build_structural_model

__all__ = ["default_cache_dir", "model_cache_key", "cache_path", "load_structural_model"]

_SOURCE_FILES = ("geometry.py", "mesh.py", "modes.py", "vonkarman.py", "model.py", "cache.py")


_log = logging.getLogger(__name__)


def _code_version() -> str:
    import skfem

    h = hashlib.sha256(f"skfem {getattr(skfem, '__version__', '?')}".encode())
    here = Path(__file__).parent
    for name in _SOURCE_FILES:
        h.update(name.encode())
        h.update((here / name).read_bytes())
    return h.hexdigest()


def model_cache_key(cfg: SimConfig) -> str:
    """SHA-256 hex key of everything that determines the structural model of ``cfg``."""
    payload = {
        "planform": dataclasses.asdict(cfg.planform),
        "material": dataclasses.asdict(cfg.material),
        "mesh": dataclasses.asdict(cfg.mesh),
        "n_modes": cfg.structure.n_modes,
        "code": _code_version(),
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def cache_path(cfg: SimConfig, cache_dir: str | Path | None = None) -> Path:
    """Path of the cache file of ``cfg``."""
    d = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return d / f"structure-{model_cache_key(cfg)[:24]}.npz"


def _read(path: Path, key: str, cfg: SimConfig | None = None) -> StructuralModel | None:
    """The cached model, or None if the file is missing, stale or corrupt (with a warning for the latter).

    Behind a valid checksum the content is still checked: the arrays' kinds, shapes and finiteness
    (:func:`tunnel_sim.structure.model.check_model_arrays`), the mode count and the plate's thickness
    against ``cfg``, and the DOF count against the finite-element basis of the stored mesh (built here, and
    kept: the model's point evaluation uses it).
    """
    try:
        arrays = read_checked_npz(path, key)
    except FileNotFoundError:
        return None
    except InvalidCacheFile as exc:
        _log.warning("tunnel-sim: ignoring the structural-model cache file %s: %s; rebuilding it", path, exc)
        return None
    try:
        model = StructuralModel.from_arrays(arrays)
        if cfg is not None:
            if model.n_modes != cfg.structure.n_modes:
                raise ValueError(f"it holds {model.n_modes} modes, the configuration asks for {cfg.structure.n_modes}")
            if not np.isclose(model.thickness_m, cfg.material.thickness_m, rtol=1e-12, atol=0.0):
                raise ValueError(f"its plate is {model.thickness_m!r} m thick, the configuration's "
                                 f"{cfg.material.thickness_m!r} m")
        n_dofs = int(model.fe_basis(1).N)
        if model.phi_dofs.shape[0] != n_dofs:
            raise ValueError(f"array phi_dofs has {model.phi_dofs.shape[0]} DOFs, the stored mesh's "
                             f"{model.element} basis has {n_dofs}")
    except Exception as exc:  # missing, malformed or inconsistent arrays behind a valid checksum
        _log.warning("tunnel-sim: ignoring the structural-model cache file %s: its arrays do not form a model "
                     "(%s: %s); rebuilding it", path, type(exc).__name__, exc)
        return None
    return model


def load_structural_model(
    cfg: SimConfig, cache_dir: str | Path | None = None, progress: ProgressCallback | None = None
) -> StructuralModel:
    """The structural model of ``cfg``, from the cache when valid, else built and cached.

    Parameters
    ----------
    cfg : SimConfig
    cache_dir : path, optional
        Cache directory (default :func:`default_cache_dir`).
    progress : callable(stage, fraction), optional
        Passed to :func:`build_structural_model` on a rebuild.
    """
    key = model_cache_key(cfg)
    path = cache_path(cfg, cache_dir)
    model = _read(path, key, cfg)
    if model is not None:
        return model
    model = build_structural_model(cfg, progress=progress)
    try:
        write_checked_npz(path, key, model.to_arrays())
    except OSError:
        pass  # a read-only cache directory only costs the next start a rebuild
    return model
