"""The ROM's disk cache: a hit is the fresh computation bit for bit, a distrusted file is recomputed with a
warning, and the key follows every input that determines the ROM."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

import tunnel_sim.aero.rom_cache as rom_cache
from tunnel_sim.aero import build_lattice, build_vortex_system
from tunnel_sim.aero.rom import EigenROM, build_rom
from tunnel_sim.config import AeroConfig, PlanformConfig
from tunnel_sim.storage.npz_store import InvalidCacheFile, read_checked_npz, write_checked_npz
from tunnel_sim.aero.rom_cache import RomDiskCache, rom_cache_key, rom_source_from_environment

RA = 7


def coarse_system(panels: int = 8, wake_relaxation: float = 0.98):
    """A coarse lattice (8 panels per root chord): the cache does not depend on the resolution, and it is fast."""
    return build_vortex_system(build_lattice(PlanformConfig(), AeroConfig(panels_per_root_chord=panels)), wake_relaxation)


@pytest.fixture(scope="module")
def system():
    return coarse_system()


class CountingCompute:
    """``compute`` for the cache: the pure construction, counted."""

    def __init__(self, system, n_modes=RA, static_correction=True):
        self.system, self.n_modes, self.static_correction, self.calls = system, n_modes, static_correction, 0

    def __call__(self) -> EigenROM:
        self.calls += 1
        with threadpool_limits(1):
            return build_rom(self.system, self.n_modes, self.static_correction)


def assert_same_rom(a: EigenROM, b: EigenROM) -> None:
    arrays_a, arrays_b = a.to_arrays(), b.to_arrays()
    assert arrays_a.keys() == arrays_b.keys()
    for name in arrays_a:
        assert arrays_a[name].dtype == arrays_b[name].dtype, name
        np.testing.assert_array_equal(arrays_a[name], arrays_b[name], err_msg=name)


def test_hit_returns_the_fresh_computation_bit_for_bit(tmp_path, system):
    cache = RomDiskCache(tmp_path)
    compute = CountingCompute(system)
    fresh = cache(system, RA, True, compute)
    assert compute.calls == 1
    assert cache.path_for(rom_cache_key(system, RA, True)).is_file()
    hit = cache(system, RA, True, compute)
    assert compute.calls == 1, "the second call is served from the file"
    assert_same_rom(hit, fresh)
    assert_same_rom(hit, CountingCompute(system)())  # and an independent fresh computation
    # the loaded ROM behaves: its quasi-static gain is the full system's (Hall's correction is exact there)
    ss = hit.state_space
    x_ss = np.linalg.solve(np.eye(ss.n_states) - ss.Ad, ss.B1 + ss.B0)
    np.testing.assert_allclose(ss.C1 @ x_ss + ss.C0 @ x_ss + ss.D1 + ss.D0, system.steady_load_matrix, atol=1e-10)


def test_setup_serves_the_cached_rom_to_a_new_process(tmp_path):
    from tunnel_sim.aeroelastic.options.build import build_setup
    from tunnel_sim.aeroelastic.solvers.flutter import find_flutter

    first = build_setup(rom_source=RomDiskCache(tmp_path))
    computed = first.rom()
    assert len(list(tmp_path.glob("rom-*.npz"))) == 1

    def cache_only(system, n_modes, static_correction, compute):
        return RomDiskCache(tmp_path)(system, n_modes, static_correction, lambda: pytest.fail("recomputed"))

    second = build_setup(rom_source=cache_only)  # as a later process would: a fresh setup, the ROM from the file
    assert_same_rom(second.rom(), computed)
    fp1 = find_flutter(first.model("rom"), 0.0, (30.0, 60.0), 2.0, max_frequency_hz=60.0)
    fp2 = find_flutter(second.model("rom"), 0.0, (30.0, 60.0), 2.0, max_frequency_hz=60.0)
    assert fp1.status == fp2.status == "found"
    assert fp2.speed_mps == fp1.speed_mps and fp2.frequency_hz == fp1.frequency_hz


def _damage(path, how: str, key: str) -> None:
    if how == "garbage":
        path.write_bytes(b"not an npz file at all")
    elif how == "truncated":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    elif how == "empty":
        path.write_bytes(b"")
    else:
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
        if how == "changed_value":  # silent corruption of one number: the checksum catches it
            arrays["Ad"] = arrays["Ad"] * (1.0 + 1e-12)
            np.savez(path, **arrays)
        elif how == "foreign_key":  # a valid cache file, written for other inputs
            arrays["cache_key"] = np.array("0" * 64)
            np.savez(path, **arrays)
        elif how == "no_checksum":
            del arrays["checksum"]
            np.savez(path, **arrays)
        elif how == "pickled_object":  # an object array would need unpickling: never loaded
            arrays["Ad"] = np.array([{"x": 1}], dtype=object)
            np.savez(path, **arrays)
        else:  # consistent key and checksum around arrays that do not fit the system: the shape check
            del arrays["cache_key"], arrays["checksum"]
            if how == "wrong_shape":
                arrays["basis"] = arrays["basis"][:-1]
            elif how == "not_finite":
                arrays["Ad"] = np.where(np.eye(arrays["Ad"].shape[0]) > 0, np.nan, arrays["Ad"])
            elif how == "missing_array":
                del arrays["D1"]
            elif how == "other_correction":
                arrays["static_correction"] = np.array(False)
            write_checked_npz(path, key, arrays)


DAMAGES = ["garbage", "truncated", "empty", "changed_value", "foreign_key", "no_checksum", "pickled_object",
           "wrong_shape", "not_finite", "missing_array", "other_correction"]


@pytest.mark.parametrize("how", DAMAGES)
def test_distrusted_file_is_recomputed_with_a_warning(tmp_path, system, caplog, how):
    cache = RomDiskCache(tmp_path)
    compute = CountingCompute(system)
    good = cache(system, RA, True, compute)
    key = rom_cache_key(system, RA, True)
    path = cache.path_for(key)
    _damage(path, how, key)
    with caplog.at_level(logging.WARNING, logger="tunnel_sim.aero.rom_cache"):
        again = cache(system, RA, True, compute)
    assert compute.calls == 2, "the damaged file is not trusted"
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and str(path) in warnings[0].getMessage()
    assert_same_rom(again, good)
    caplog.clear()
    assert_same_rom(cache(system, RA, True, compute), good)  # the rewritten file is valid again
    assert compute.calls == 2 and not caplog.records


def test_oversized_file_is_refused_before_it_is_loaded(tmp_path):
    path = tmp_path / "big.npz"
    write_checked_npz(path, "k", {"a": np.zeros(1000)})
    assert read_checked_npz(path, "k")["a"].shape == (1000,)
    with pytest.raises(InvalidCacheFile, match="bytes"):
        read_checked_npz(path, "k", max_bytes=4000)
    with pytest.raises(FileNotFoundError):
        read_checked_npz(tmp_path / "absent.npz", "k")


def test_unwritable_directory_still_gives_the_rom(tmp_path, system, caplog):
    blocker = tmp_path / "not_a_directory"
    blocker.write_text("a file where the cache directory should be")
    compute = CountingCompute(system)
    with caplog.at_level(logging.WARNING, logger="tunnel_sim.aero.rom_cache"):
        rom = RomDiskCache(blocker)(system, RA, True, compute)
    assert compute.calls == 1 and rom.n_states in (RA, RA + 1)
    assert any("cannot write" in r.getMessage() for r in caplog.records)


def test_key_follows_every_input(system, monkeypatch):
    base = rom_cache_key(system, RA, True)
    assert rom_cache_key(coarse_system(), RA, True) == base, "an identical system built again shares the entry"
    changed = {
        "Ra": rom_cache_key(system, RA + 2, True),
        "static correction": rom_cache_key(system, RA, False),
        "wake relaxation": rom_cache_key(coarse_system(wake_relaxation=0.95), RA, True),
        "lattice resolution": rom_cache_key(coarse_system(panels=9), RA, True),
    }
    nudged = dataclasses.replace(system)  # same lattice and matrices; then one element of P moved by one ulp
    p = system.P.copy()
    p[3, 5] = np.nextafter(p[3, 5], np.inf)
    nudged.__dict__["P"] = p
    changed["one ulp of P"] = rom_cache_key(nudged, RA, True)
    monkeypatch.setattr(rom_cache, "FORMAT_VERSION", rom_cache.FORMAT_VERSION + 1)
    changed["format version"] = rom_cache_key(system, RA, True)
    monkeypatch.undo()
    monkeypatch.setattr(rom_cache, "_code_digest", lambda: "other code")
    changed["code"] = rom_cache_key(system, RA, True)
    monkeypatch.setattr(rom_cache.np, "__version__", "0.0.0")
    changed["numpy version"] = rom_cache_key(system, RA, True)
    for what, key in changed.items():
        assert key != base, what
    assert len(set(changed.values())) == len(changed)


def test_environment_selects_and_disables_the_cache(tmp_path, monkeypatch, system):
    monkeypatch.delenv("VWT_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv("VWT_ROM_CACHE", raising=False)
    source = rom_source_from_environment()
    assert source is not None and source.directory == tmp_path / "xdg" / "vwt"
    source(system, RA, True, CountingCompute(system))
    assert len(list((tmp_path / "xdg" / "vwt").glob("rom-*.npz"))) == 1
    monkeypatch.setenv("VWT_CACHE_DIR", str(tmp_path / "own"))
    assert rom_source_from_environment().directory == tmp_path / "own"
    for off in ("off", "0", "false", "NO"):
        monkeypatch.setenv("VWT_ROM_CACHE", off)
        assert rom_source_from_environment() is None
