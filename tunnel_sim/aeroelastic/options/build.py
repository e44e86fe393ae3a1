"""Assemble the aeroelastic model of a configuration: plate modes + vortex lattice (+ ROM).

This is the only place where the structure and the aerodynamics meet the configuration; the solver
modules work on the resulting :class:`~tunnel_sim.aeroelastic.model.system.AeroelasticModel` alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable, Protocol

import numpy as np

from tunnel_sim.aero import DiscreteVortexSystem, ModalTransfer, VortexLattice, build_lattice, build_vortex_system, modal_transfer
from tunnel_sim.aero.rom import EigenROM, build_rom
from tunnel_sim.aeroelastic.model.system import AeroelasticModel, ModalStructure
from tunnel_sim.arrays import Array
from tunnel_sim.config import SimConfig
from tunnel_sim.structure import StructuralModel, load_structural_model

__all__ = ["AeroelasticSetup", "RomSource", "build_setup", "AERO_MODELS"]

AERO_MODELS = ("full", "rom")


class RomSource(Protocol):
    """Where a setup's ROM comes from when it is not simply computed (e.g. an on-disk cache, a shell's concern).

    Called with the vortex system, Ra, the static-correction flag and ``compute`` (the pure construction of
    exactly that ROM); returns the ROM, either ``compute()`` or one known to be identical to it.
    """

    def __call__(self, system: DiscreteVortexSystem, n_modes: int, static_correction: bool,
                 compute: Callable[[], EigenROM]) -> EigenROM: ...


@dataclass
class AeroelasticSetup:
    """Structure, lattice and vortex system of one configuration, and the aeroelastic models built on them.

    Attributes
    ----------
    cfg : SimConfig
    structure : StructuralModel
    lattice : VortexLattice
    vortex : DiscreteVortexSystem
    transfer : ModalTransfer
    tip_point_m : ndarray, shape (2,)
        The wing tip (trailing-edge tip vertex), where the theory's tip deflection is taken, m.
    tip_mode_values : ndarray, shape (n,)
        Mode shapes at the tip, per unit modal coordinate.
    rom_source : RomSource or None
        Provider of the ROM (None: computed here, in memory only).
    """

    cfg: SimConfig
    structure: StructuralModel
    lattice: VortexLattice
    vortex: DiscreteVortexSystem
    transfer: ModalTransfer
    tip_point_m: Array
    tip_mode_values: Array
    rom_source: RomSource | None = field(default=None, repr=False)
    _roms: dict = field(default_factory=dict, repr=False)

    def modal_structure(self, inplane_bc: str | None = None, modal_damping: float | None = None) -> ModalStructure:
        """Modal structure with the configured (or given) in-plane condition and damping."""
        bc = self.cfg.structure.inplane_bc if inplane_bc is None else inplane_bc
        zeta = self.cfg.structure.modal_damping if modal_damping is None else float(modal_damping)
        if not 0.0 <= zeta < 1.0:
            raise ValueError(f"modal damping must lie in [0, 1), got {zeta!r}")
        n = self.structure.n_modes
        return ModalStructure(self.structure.omega_rad_s, np.full(n, zeta), self.structure.quartic_tensors[bc])

    def rom(self, n_modes: int | None = None, static_correction: bool | None = None) -> EigenROM:
        """Hall's eigenmode ROM of the lattice (cached per (Ra, correction))."""
        ra = self.cfg.aero.rom_modes if n_modes is None else int(n_modes)
        corr = self.cfg.aero.rom_static_correction if static_correction is None else bool(static_correction)
        key = (ra, corr)
        if key not in self._roms:
            def compute() -> EigenROM:
                return build_rom(self.vortex, ra, corr, eig=self._aero_eigen)

            self._roms[key] = compute() if self.rom_source is None else self.rom_source(self.vortex, ra, corr, compute)
        return self._roms[key]

    @cached_property
    def _aero_eigen(self):
        from threadpoolctl import threadpool_limits

        from tunnel_sim.aero.eigen import aero_eigen

        with threadpool_limits(1):  # multithreaded BLAS slows this mid-size eigensolve several-fold on 2 cores
            return aero_eigen(self.vortex)

    def model(
        self,
        aero_model: str = "full",
        inplane_bc: str | None = None,
        modal_damping: float | None = None,
        air_density_kg_m3: float | None = None,
    ) -> AeroelasticModel:
        """The aeroelastic model with the full lattice (``"full"``) or the ROM (``"rom"``)."""
        if aero_model not in AERO_MODELS:
            raise ValueError(f"aero model {aero_model!r} is not one of {', '.join(AERO_MODELS)}")
        rho = self.cfg.flow.air_density_kg_m3 if air_density_kg_m3 is None else float(air_density_kg_m3)
        structure = self.modal_structure(inplane_bc, modal_damping)
        if aero_model == "full":
            ss = self.vortex.as_state_space()
        else:
            ss = self.rom().state_space
        return AeroelasticModel(
            structure,
            ss,
            self.transfer,
            grid_step_m=self.lattice.grid_step_m,
            air_density_kg_m3=rho,
            steady_panel_gain=self.vortex.steady_load_matrix,
            aero_name=aero_model,
            aero_options=self.aero_options,
        )

    @cached_property
    def aero_options(self):
        """The configuration's aerodynamic options (``aero.leading_edge_vortex``, ``aero.deformed_static_lattice``),
        None when both are off."""
        from tunnel_sim.aeroelastic.options.aero_options import build_aero_options

        return build_aero_options(self.cfg.aero, self.cfg.planform, self.vortex, self.transfer, self.structure.evaluate)

    def mode_values_at(self, point_m: Array) -> Array:
        """Mode shapes at one point of the plate, per unit modal coordinate, shape (n,).

        Parameters
        ----------
        point_m : array_like, shape (2,)
            (x, y), m, on the plate (within 1 mm of it).

        Raises
        ------
        ValueError
            If the point is not on the plate.
        """
        from tunnel_sim.structure.geometry import planform_from_config

        p = np.asarray(point_m, dtype=float).reshape(2)
        if not np.all(np.isfinite(p)) or planform_from_config(self.cfg.planform).signed_distance_m(p[None, :])[0] > 1e-3:
            raise ValueError(f"point ({p[0]:g}, {p[1]:g}) m is not on the plate")
        return self.structure.evaluate(p[None, :]).w[0]

    def tip_deflection_m(self, q: Array) -> Array:
        """Tip deflection for modal coordinates q (n,) or a history (T, n), m."""
        return np.asarray(q) @ self.tip_mode_values


def build_setup(cfg: SimConfig | None = None, cache_dir=None, rom_source: RomSource | None = None) -> AeroelasticSetup:
    """Build (or load from the cache) the structure and build the lattice of a configuration.

    Parameters
    ----------
    cfg : SimConfig, optional
        Configuration (the paper's defaults when None).
    cache_dir : path, optional
        Structural-model cache directory (default: :func:`tunnel_sim.structure.default_cache_dir`).
    rom_source : RomSource, optional
        Provider of the ROM (e.g. :class:`tunnel_sim.aero.rom_cache.RomDiskCache`, which the command lines pass);
        by default the ROM is computed on first use.
    """
    cfg = SimConfig() if cfg is None else cfg
    structure = load_structural_model(cfg, cache_dir=cache_dir)
    lattice = build_lattice(cfg.planform, cfg.aero)
    vortex = build_vortex_system(lattice, cfg.aero.wake_relaxation)
    transfer = modal_transfer(lattice, structure.evaluate)
    verts = cfg.planform.vertices_m()
    tip = np.array(verts[2], dtype=float)  # trailing-edge tip vertex
    tip_values = structure.evaluate(tip[None, :]).w[0]
    return AeroelasticSetup(cfg, structure, lattice, vortex, transfer, tip, tip_values, rom_source)
