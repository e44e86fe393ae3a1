"""Issue 32, cases 4-5: cache files that are not what they seem are recomputed with a warning, never trusted.

Case 4: a FIFO, a link to ``/dev/zero`` or a directory at the ROM or structure cache path must neither block
nor exhaust memory (each read runs in a thread with a deadline; a FIFO is unblocked afterwards so the test
ends either way). Case 5: a structure cache file whose checksum is valid (re-signed with
:func:`write_checked_npz`) but whose arrays are not a model of this configuration is rebuilt with a warning,
and the rebuilt model is the fresh one.
"""

from __future__ import annotations

import logging
import os
import threading
from pathlib import Path

import numpy as np
import pytest

import tunnel_sim.structure.cache as cache
from test_rom_cache import RA, CountingCompute, assert_same_rom, coarse_system
from test_structure_cache import counting_builds, small_config  # noqa: F401 (fixture)
from tunnel_sim.aero.rom_cache import RomDiskCache, rom_cache_key
from tunnel_sim.storage.npz_store import InvalidCacheFile, read_checked_npz, write_checked_npz
from tunnel_sim.structure import load_structural_model

DEADLINE_S = 20.0


def _replace_with(path: Path, kind: str) -> None:
    path.unlink(missing_ok=True)
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "dev_zero":
        path.symlink_to("/dev/zero")
    else:
        path.mkdir()


def _within_deadline(fn, path: Path):
    """``fn()`` in a thread; fails the test if it has not returned within DEADLINE_S (then unblocks a FIFO)."""
    out: list = []
    errors: list = []

    def target() -> None:
        try:
            out.append(fn())
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    t = threading.Thread(target=target, daemon=True)
    t.start()
    t.join(DEADLINE_S)
    if t.is_alive():
        if path.is_fifo():  # the reader waits for a writer: be one, so that the thread ends
            with open(path, "wb", buffering=0):
                pass
        pytest.fail(f"reading {path} did not return within {DEADLINE_S:g} s")
    if errors:
        raise errors[0]
    return out[0]


@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "directory"])
def test_read_checked_npz_refuses_what_is_not_a_regular_file(tmp_path, kind):
    path = tmp_path / "rom-x.npz"
    _replace_with(path, kind)

    def read():
        with pytest.raises(InvalidCacheFile, match="not a regular file"):
            read_checked_npz(path, "k")
        return True

    assert _within_deadline(read, path)


@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "directory"])
def test_rom_cache_path_that_is_not_a_regular_file_is_recomputed_with_a_warning(tmp_path, kind, caplog):
    system = coarse_system()
    cache_ = RomDiskCache(tmp_path)
    compute = CountingCompute(system)
    path = cache_.path_for(rom_cache_key(system, RA, True))
    path.parent.mkdir(parents=True, exist_ok=True)
    _replace_with(path, kind)
    with caplog.at_level(logging.WARNING, logger="tunnel_sim.aero.rom_cache"):
        rom = _within_deadline(lambda: cache_(system, RA, True, compute), path)
    assert compute.calls == 1
    assert any(str(path) in r.getMessage() and "not a regular file" in r.getMessage() for r in caplog.records)
    if kind != "directory":  # the atomic rename put a valid file in place of the FIFO or the link
        assert path.is_file() and not path.is_symlink()
        assert_same_rom(cache_(system, RA, True, compute), rom)
        assert compute.calls == 1


@pytest.mark.parametrize("kind", ["fifo", "dev_zero"])
def test_structure_cache_path_that_is_not_a_regular_file_is_rebuilt(tmp_path, kind, counting_builds, caplog):  # noqa: F811
    cfg = small_config()
    path = cache.cache_path(cfg, tmp_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _replace_with(path, kind)
    with caplog.at_level(logging.WARNING, logger="tunnel_sim.structure.cache"):
        model = _within_deadline(lambda: load_structural_model(cfg, cache_dir=tmp_path), path)
    assert len(counting_builds) == 1 and model.n_modes == 4
    assert any("not a regular file" in r.getMessage() for r in caplog.records)
    assert path.is_file() and not path.is_symlink()


def _resign(path: Path, key: str, change) -> None:
    """Rewrite the cache file with its arrays changed by ``change`` and a valid checksum for the new arrays."""
    arrays = read_checked_npz(path, key)
    change(arrays)
    write_checked_npz(path, key, arrays)


CONTENT_DAMAGES = {
    "quartic_wrong_shape": lambda a: a.__setitem__("quartic_zero", np.zeros((2, 2, 2, 2))),
    "phi_fewer_modes": lambda a: a.__setitem__("phi_dofs", a["phi_dofs"][:, :2]),
    "phi_fewer_dofs": lambda a: a.__setitem__("phi_dofs", a["phi_dofs"][:-7]),
    "omega_nan": lambda a: a.__setitem__("omega_rad_s", np.full_like(a["omega_rad_s"], np.nan)),
    "omega_negative": lambda a: a.__setitem__("omega_rad_s", -a["omega_rad_s"]),
    "triangles_out_of_range": lambda a: a.__setitem__("mesh_triangles", a["mesh_triangles"] + 10**6),
    "triangles_float": lambda a: a.__setitem__("mesh_triangles", a["mesh_triangles"].astype(float)),
    "vertex_w_transposed": lambda a: a.__setitem__("vertex_w", np.ascontiguousarray(a["vertex_w"].T)),
    "planform_strings": lambda a: a.__setitem__("planform", np.array(["a"] * 6)),
    "element_unknown": lambda a: a.__setitem__("element", np.array("hermite")),
    "other_mode_count": lambda a: [a.__setitem__(k, v) for k, v in _fewer_modes(a, 3).items()],
    "plate_zero": lambda a: a.__setitem__("plate", np.zeros(2)),
    "missing_array": lambda a: a.pop("vertex_w"),
}


def _fewer_modes(a: dict, n: int) -> dict:
    """A self-consistent model of ``n`` modes (all shapes agree), which the configuration does not ask for."""
    return {"omega_rad_s": a["omega_rad_s"][:n], "phi_dofs": a["phi_dofs"][:, :n],
            "quartic_zero": a["quartic_zero"][:n, :n, :n, :n], "quartic_full": a["quartic_full"][:n, :n, :n, :n],
            "uniform_pressure_load": a["uniform_pressure_load"][:n], "vertex_w": a["vertex_w"][:, :n]}


@pytest.mark.parametrize("damage", sorted(CONTENT_DAMAGES))
def test_structure_cache_with_valid_checksum_but_bad_content_is_rebuilt(tmp_path, damage, counting_builds,  # noqa: F811
                                                                       caplog):
    cfg = small_config()
    good = load_structural_model(cfg, cache_dir=tmp_path)
    path = cache.cache_path(cfg, tmp_path)
    _resign(path, cache.model_cache_key(cfg), CONTENT_DAMAGES[damage])
    with caplog.at_level(logging.WARNING, logger="tunnel_sim.structure.cache"):
        model = load_structural_model(cfg, cache_dir=tmp_path)
        tip = model.point_load(0.381, 0.381)  # the model is usable: a bad cache would fail here or above
    assert len(counting_builds) == 2, "the bad file is not trusted"
    assert any(str(path) in r.getMessage() and "rebuilding" in r.getMessage() for r in caplog.records)
    np.testing.assert_allclose(model.omega_rad_s, good.omega_rad_s, rtol=1e-10)
    np.testing.assert_allclose(tip, good.point_load(0.381, 0.381), rtol=1e-10)
    load_structural_model(cfg, cache_dir=tmp_path)  # the rewritten file is trusted again
    assert len(counting_builds) == 2
