"""Typed configuration of the virtual tunnel, with the paper's values as defaults.

Every section is a frozen dataclass whose defaults are the values of Attar, Dowell & Tang (Table 2 and
Section 4) or, for the rig, of ``docs/EXPERIMENT.md``. Values are checked when a section is built:
an out-of-range value raises :class:`ConfigError` naming the dotted key and the allowed range. A whole
configuration is read from TOML and written back by :mod:`tunnel_sim.config_toml` (``load_config``,
``dump_toml``; unknown keys are rejected).

Frames and units: x is streamwise (downstream positive) from the root apex, y is spanwise from the root
chord, z is normal to the undeformed plate; SI units throughout (m, s, kg, Pa, V), angles in degrees where
the name says ``_deg``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "ConfigError",
    "PlanformConfig",
    "MaterialConfig",
    "MeshConfig",
    "StructureConfig",
    "AeroConfig",
    "FlowConfig",
    "TunnelConfig",
    "TurbulenceConfig",
    "MountConfig",
    "AccelerometerConfig",
    "StrainGaugeConfig",
    "DaqConfig",
    "ProtectionConfig",
    "NodeConfig",
    "SimConfig",
    "InstrumentsConfig",
    "clip_text",
    "short_repr",
]


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range.

    Parameters
    ----------
    key : str
        Dotted key of the offending value, e.g. ``"material.poisson_ratio"``.
    message : str
        What is wrong and what is allowed.
    """

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        super().__init__(f"{key}: {message}")


def _in_range(
    section: str,
    name: str,
    value: float,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
) -> None:
    """Raise :class:`ConfigError` unless ``lo (<|<=) value (<|<=) hi``."""
    key = f"{section}.{name}" if section else name
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(key, f"expected a number, got {short_repr(value)}")
    try:
        finite = math.isfinite(value)
    except OverflowError:  # an integer beyond the float range
        finite = False
    if not finite:
        raise ConfigError(key, f"must be finite, got {short_repr(value)}")
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    rng = f"{left}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}{right}"
    bad_lo = lo is not None and (value <= lo if lo_open else value < lo)
    bad_hi = hi is not None and (value >= hi if hi_open else value > hi)
    if bad_lo or bad_hi:
        raise ConfigError(key, f"{short_repr(value)} is outside the allowed range {rng}")


def _one_of(section: str, name: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ConfigError(f"{section}.{name}", f"{short_repr(value)} is not one of {', '.join(allowed)}")


def clip_text(text: str, limit: int) -> str:
    """``text`` cut to ``limit`` characters (with "..." when cut)."""
    return text if len(text) <= limit else text[:limit] + "..."


def short_repr(value: Any) -> str:
    """``repr(value)`` cut to 80 characters (a 5000-character string or a huge integer in a message stays short)."""
    try:
        return clip_text(repr(value), 80)
    except ValueError:  # repr of an integer longer than the int-to-str limit
        return "an integer of more than 4300 digits"


def _point_in_polygon(x: float, y: float, vertices: list[tuple[float, float]]) -> bool:
    """True if (x, y) lies inside or on the boundary of a convex counter-clockwise polygon."""
    for (x0, y0), (x1, y1) in zip(vertices, vertices[1:] + vertices[:1]):
        if (x1 - x0) * (y - y0) - (y1 - y0) * (x - x0) < -1e-12:
            return False
    return True


@dataclass(frozen=True)
class PlanformConfig:
    """Trapezoidal half-span planform and its root clamp.

    The root chord lies on y = 0 from the apex x = 0 to x = root_chord_m. The leading edge runs from the
    apex to the tip at x = semi_span_m * tan(sweep), y = semi_span_m; the tip chord starts there. The
    paper's plate (default) is the right isosceles triangle: tip chord 0, 45 deg sweep, so the trailing
    edge is the line x = a. A rectangle is tip chord = root chord and sweep 0.

    Attributes
    ----------
    root_chord_m : float
        Root chord a, m (paper: 0.381).
    tip_chord_m : float
        Tip chord, m (0 for the delta).
    semi_span_m : float
        Semi-span b, m (paper: 0.381).
    leading_edge_sweep_deg : float
        Leading-edge sweep, deg (paper: 45).
    clamp_fraction : float
        Centred fraction of the root chord that is clamped, in (0, 1] (paper: 0.6, i.e. 0.2a..0.8a).
    """

    root_chord_m: float = 0.381
    tip_chord_m: float = 0.0
    semi_span_m: float = 0.381
    leading_edge_sweep_deg: float = 45.0
    clamp_fraction: float = 0.6

    def __post_init__(self) -> None:
        s = "planform"
        _in_range(s, "root_chord_m", self.root_chord_m, 0.0, 10.0, lo_open=True)
        _in_range(s, "tip_chord_m", self.tip_chord_m, 0.0, self.root_chord_m)
        _in_range(s, "semi_span_m", self.semi_span_m, 0.0, 10.0, lo_open=True)
        _in_range(s, "leading_edge_sweep_deg", self.leading_edge_sweep_deg, -60.0, 80.0)
        _in_range(s, "clamp_fraction", self.clamp_fraction, 0.0, 1.0, lo_open=True)
        # The polygon must be simple and convex (a trapezoid): the tip's trailing edge must lie
        # downstream of its leading edge, and the trailing edge may not cross the leading edge.
        x_le_tip = self.semi_span_m * math.tan(math.radians(self.leading_edge_sweep_deg))
        verts = self.vertices_m()
        area = 0.0
        for (x0, y0), (x1, y1) in zip(verts, verts[1:] + verts[:1]):
            area += x0 * y1 - x1 * y0
        if area <= 1e-12 or x_le_tip + self.tip_chord_m < 0.0:
            raise ConfigError(
                "planform",
                f"vertices {verts} do not form a valid (counter-clockwise, non-degenerate) polygon; "
                "check tip_chord_m, semi_span_m and leading_edge_sweep_deg",
            )

    def vertices_m(self) -> list[tuple[float, float]]:
        """Polygon vertices (x, y) in m, counter-clockwise, starting at the apex.

        Returns
        -------
        list of (float, float)
            3 vertices for a triangle (tip chord 0), 4 for a trapezoid.
        """
        a, b, ct = self.root_chord_m, self.semi_span_m, self.tip_chord_m
        x_le_tip = b * math.tan(math.radians(self.leading_edge_sweep_deg))
        verts = [(0.0, 0.0), (a, 0.0), (x_le_tip + ct, b)]
        if ct > 0.0:
            verts.append((x_le_tip, b))
        return verts

    @property
    def clamp_interval_m(self) -> tuple[float, float]:
        """(x_start, x_end) of the clamped part of the root chord, m."""
        a, f = self.root_chord_m, self.clamp_fraction
        return (0.5 * a * (1.0 - f), 0.5 * a * (1.0 + f))


@dataclass(frozen=True)
class MaterialConfig:
    """Isotropic plate material (Table 2: Lucite).

    Attributes
    ----------
    youngs_modulus_pa : float
        E, Pa.
    density_kg_m3 : float
        Material density, kg/m^3.
    poisson_ratio : float
        nu, in (0, 0.5).
    thickness_m : float
        Plate thickness h, m (Table 2: 2.39 mm).
    """

    youngs_modulus_pa: float = 3.3e9
    density_kg_m3: float = 1145.0
    poisson_ratio: float = 0.45
    thickness_m: float = 0.00239

    def __post_init__(self) -> None:
        s = "material"
        _in_range(s, "youngs_modulus_pa", self.youngs_modulus_pa, 0.0, 1e13, lo_open=True)
        _in_range(s, "density_kg_m3", self.density_kg_m3, 0.0, 1e5, lo_open=True)
        _in_range(s, "poisson_ratio", self.poisson_ratio, 0.0, 0.5, lo_open=True, hi_open=True)
        _in_range(s, "thickness_m", self.thickness_m, 0.0, 0.1, lo_open=True)

    @property
    def flexural_rigidity_nm(self) -> float:
        """D = E h^3 / (12 (1 - nu^2)), N m."""
        return self.youngs_modulus_pa * self.thickness_m**3 / (12.0 * (1.0 - self.poisson_ratio**2))

    @property
    def mass_per_area_kg_m2(self) -> float:
        """m_p = rho h, kg/m^2."""
        return self.density_kg_m3 * self.thickness_m


@dataclass(frozen=True)
class MeshConfig:
    """Structural finite-element mesh.

    Attributes
    ----------
    element : str
        Kirchhoff plate element of scikit-fem: ``"argyris"`` (C1 quintic) or ``"morley"``.
    divisions : int
        Number of element divisions along the root chord; the mesh is refined uniformly from it.
    clamp_refinement_levels : int
        Levels of local refinement at the two clamp ends, in [0, 10]: each halves the elements within
        a base element size times 2^-level of a clamp end, where the clamped-to-free transition makes
        the bending field singular (uniform meshes converge only linearly there).

    The defaults (10 divisions, 5 levels; 1709 Argyris DOFs) put the first 10 frequencies within 0.35 % of
    a 40-division, 9-level mesh (tests/test_structure_modes.py) at a build cost of about a second.
    """

    element: str = "argyris"
    divisions: int = 10
    clamp_refinement_levels: int = 5

    def __post_init__(self) -> None:
        _one_of("mesh", "element", self.element, ("argyris", "morley"))
        _in_range("mesh", "divisions", self.divisions, 2, 200)
        if not isinstance(self.divisions, int):
            raise ConfigError("mesh.divisions", f"expected an integer, got {self.divisions!r}")
        _in_range("mesh", "clamp_refinement_levels", self.clamp_refinement_levels, 0, 10)
        if not isinstance(self.clamp_refinement_levels, int):
            raise ConfigError(
                "mesh.clamp_refinement_levels", f"expected an integer, got {self.clamp_refinement_levels!r}"
            )


@dataclass(frozen=True)
class StructureConfig:
    """Modal structural model (Section 2.1).

    Attributes
    ----------
    n_modes : int
        Out-of-plane modes kept, nxy (paper: 10).
    modal_damping : float
        Modal damping ratio zeta on every mode (paper: 0.04), in [0, 1).
    inplane_bc : str
        In-plane root condition: ``"zero"`` (free but for rigid motion; the paper's main case) or
        ``"full"`` (u = v = 0 on the clamp).
    """

    n_modes: int = 10
    modal_damping: float = 0.04
    inplane_bc: str = "zero"

    def __post_init__(self) -> None:
        _in_range("structure", "n_modes", self.n_modes, 1, 60)
        if not isinstance(self.n_modes, int):
            raise ConfigError("structure.n_modes", f"expected an integer, got {self.n_modes!r}")
        _in_range("structure", "modal_damping", self.modal_damping, 0.0, 1.0, hi_open=True)
        _one_of("structure", "inplane_bc", self.inplane_bc, ("zero", "full"))


@dataclass(frozen=True)
class AeroConfig:
    """Unsteady vortex lattice (Section 2.2, Table 2) and its reduced-order model (Section 2.4).

    Attributes
    ----------
    panels_per_root_chord : int
        Grid divisions along the root chord; the grid is square with side d = a / n (paper: 15,
        giving 120 plate panels on the delta).
    wake_length_root_chords : float
        Wake length in root chords (paper: 2.33, i.e. 35 rows at n = 15).
    wake_relaxation : float
        Relaxation factor alpha of the last wake row (Eq. 10), in [0.9, 1].
    mirror : bool
        Reflection plane at the root (the tunnel floor); off in the paper.
    rom_modes : int
        Aerodynamic eigenmodes kept in the ROM, Ra (paper: 7).
    rom_static_correction : bool
        Add Hall's quasi-static correction to the ROM.
    leading_edge_vortex : bool
        Aerodynamic option (off in the paper): add Polhamus's leading-edge-suction-analogy vortex lift,
        per strip and quasi-steady, to the static equilibrium and the perturbation flutter
        (:mod:`tunnel_sim.aero.polhamus`).
    deformed_static_lattice : bool
        Aerodynamic option (off in the paper): put the vortex lattice, its flow tangency and its load
        directions on the static equilibrium surface at each angle and speed (iterated to convergence) and
        linearise the flutter about it (:mod:`tunnel_sim.aero.deformed`).
    vortex_lift_application : str
        Where each strip's vortex lift acts: ``"leading_edge"`` (default: on the strip's leading-edge panel,
        where the suction it replaces acts) or ``"strip_loading"`` (spread over the strip's panels like its
        potential loading, i.e. at the potential centre of pressure, after Snyder & Lamar). A sensitivity
        switch of the vortex-lift option, not a fitted parameter.
    geometric_nonlinear_march : bool
        Aerodynamic option (off in the paper): in the LCO march (``tunnel-sim lco``, the theory's LCO map;
        full lattice) the lattice follows the deforming plate, its wake shed from the moving trailing edge
        (:mod:`tunnel_sim.aeroelastic.marchers.geometric_march`). About 100 times the cost of the linear march.
    deformed_static_tolerance : float
        Convergence of the shape/load iteration of ``deformed_static_lattice``: change of the modal
        coordinates relative to their size, in [1e-12, 1e-2].
    """

    panels_per_root_chord: int = 15
    wake_length_root_chords: float = 2.33
    wake_relaxation: float = 0.98
    mirror: bool = False
    rom_modes: int = 7
    rom_static_correction: bool = True
    leading_edge_vortex: bool = False
    deformed_static_lattice: bool = False
    vortex_lift_application: str = "leading_edge"
    geometric_nonlinear_march: bool = False
    deformed_static_tolerance: float = 1e-8

    def __post_init__(self) -> None:
        s = "aero"
        _in_range(s, "deformed_static_tolerance", self.deformed_static_tolerance, 1e-12, 1e-2)
        _one_of(s, "vortex_lift_application", self.vortex_lift_application, ("leading_edge", "strip_loading"))
        for name in ("mirror", "rom_static_correction", "leading_edge_vortex", "deformed_static_lattice",
                     "geometric_nonlinear_march"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{s}.{name}", f"expected true or false, got {getattr(self, name)!r}")
        _in_range(s, "panels_per_root_chord", self.panels_per_root_chord, 2, 100)
        _in_range(s, "wake_length_root_chords", self.wake_length_root_chords, 0.1, 50.0)
        _in_range(s, "wake_relaxation", self.wake_relaxation, 0.9, 1.0)
        _in_range(s, "rom_modes", self.rom_modes, 1, 500)

    @property
    def wake_rows(self) -> int:
        """Number of wake rows: the wake length in grid steps, rounded (paper: 35)."""
        return max(1, int(round(self.wake_length_root_chords * self.panels_per_root_chord)))


@dataclass(frozen=True)
class FlowConfig:
    """Free stream.

    Attributes
    ----------
    air_density_kg_m3 : float
        rho_inf, kg/m^3 (Table 2: 1.225).
    """

    air_density_kg_m3: float = 1.225

    def __post_init__(self) -> None:
        _in_range("flow", "air_density_kg_m3", self.air_density_kg_m3, 0.0, 20.0, lo_open=True)


@dataclass(frozen=True)
class TurbulenceConfig:
    """Free-stream turbulence: a frozen gust field convected over the plate.

    Attributes
    ----------
    intensity : float
        Turbulence intensity sigma_u / U (both components), in [0, 0.2] (docs/EXPERIMENT.md: ~0.3-1 %).
    length_scale_m : float
        Integral length scale, m (of the order of the test section).
    spectrum : str
        ``"dryden"`` or ``"von_karman"``.
    vertical : bool
        Include the normal (vertical) component.
    streamwise : bool
        Include the streamwise component.
    spanwise : str
        ``"isotropic"``: the lattice's strips see partially correlated gusts, as in isotropic turbulence
        (with L = 0.5 m the root and tip strips correlate only about 0.3); ``"correlated"``: one gust for
        the whole span (a function of x only).
    """

    intensity: float = 0.005
    length_scale_m: float = 0.5
    spectrum: str = "dryden"
    vertical: bool = True
    streamwise: bool = True
    spanwise: str = "isotropic"

    def __post_init__(self) -> None:
        _in_range("tunnel.turbulence", "intensity", self.intensity, 0.0, 0.2)
        _in_range("tunnel.turbulence", "length_scale_m", self.length_scale_m, 0.0, 100.0, lo_open=True)
        _one_of("tunnel.turbulence", "spectrum", self.spectrum, ("dryden", "von_karman"))
        _one_of("tunnel.turbulence", "spanwise", self.spanwise, ("isotropic", "correlated"))


@dataclass(frozen=True)
class TunnelConfig:
    """The tunnel: speed range, fan lag, turbulence.

    Attributes
    ----------
    speed_max_mps : float
        Highest speed the tunnel accepts, m/s (about 60).
    speed_min_running_mps : float
        Lowest non-zero speed the aeroelastic model is stepped at, m/s (the time step U dt = d grows
        without bound as U -> 0; below this the plate is stepped in still air).
    fan_time_constant_s : float
        First-order lag of the fan's speed response, s.
    estop_deceleration_mps2 : float
        Deceleration of the fan's brake after an emergency stop, m/s^2: the speed falls at this constant rate
        to zero (not the lag's exponential spin-down). The default, 30 m/s^2, is the fastest deceleration the
        fan shows in normal use: the lag's initial ``speed_max_mps / fan_time_constant_s`` from full speed.
    turbulence : TurbulenceConfig
        Gust field.
    """

    speed_max_mps: float = 60.0
    speed_min_running_mps: float = 2.0
    fan_time_constant_s: float = 2.0
    estop_deceleration_mps2: float = 30.0
    turbulence: TurbulenceConfig = field(default_factory=TurbulenceConfig)

    def __post_init__(self) -> None:
        _in_range("tunnel", "speed_max_mps", self.speed_max_mps, 0.0, 300.0, lo_open=True)
        _in_range("tunnel", "speed_min_running_mps", self.speed_min_running_mps, 0.0, self.speed_max_mps, lo_open=True)
        _in_range("tunnel", "fan_time_constant_s", self.fan_time_constant_s, 0.0, 120.0)
        _in_range("tunnel", "estop_deceleration_mps2", self.estop_deceleration_mps2, 0.0, 1000.0, lo_open=True)


@dataclass(frozen=True)
class MountConfig:
    """Root angle-of-attack mount.

    Attributes
    ----------
    alpha_min_deg, alpha_max_deg : float
        Allowed root angle of attack range, deg (paper: 0 to 4).
    slew_rate_deg_per_s : float
        Rate at which the mount turns to a new angle, deg/s (the angle ramps linearly to the set angle).
    alpha_change_max_speed_mps : float
        Interlock: highest tunnel speed (actual, and the set point the fan is heading to) at which the angle
        may be changed, m/s; while the mount is turning the fan is held at or below it.
    """

    alpha_min_deg: float = 0.0
    alpha_max_deg: float = 4.0
    slew_rate_deg_per_s: float = 1.0
    alpha_change_max_speed_mps: float = 10.0

    def __post_init__(self) -> None:
        _in_range("mount", "alpha_min_deg", self.alpha_min_deg, -15.0, 15.0)
        _in_range("mount", "alpha_max_deg", self.alpha_max_deg, self.alpha_min_deg, 15.0)
        _in_range("mount", "slew_rate_deg_per_s", self.slew_rate_deg_per_s, 0.0, 100.0, lo_open=True)
        _in_range("mount", "alpha_change_max_speed_mps", self.alpha_change_max_speed_mps, 0.0, 300.0)


@dataclass(frozen=True)
class AccelerometerConfig:
    """Velocity-mode accelerometer near the tip.

    Attributes
    ----------
    x_m, y_m : float
        Sensor position on the plate, m.
    sensitivity_v_per_mps : float
        True sensitivity, V/(m/s) (unknown to the analysis, which calibrates it).
    highpass_hz : float
        AC-coupling corner (first order), Hz.
    noise_v_rms : float
        White noise floor, V rms.
    added_mass_kg : float
        Sensor mass added to the plate at its position, kg (0: not modelled).
    """

    x_m: float = 0.355
    y_m: float = 0.33
    sensitivity_v_per_mps: float = 1.0
    highpass_hz: float = 0.3
    noise_v_rms: float = 2e-3
    added_mass_kg: float = 0.0

    def __post_init__(self) -> None:
        s = "instruments.accelerometer"
        _in_range(s, "x_m", self.x_m)
        _in_range(s, "y_m", self.y_m)
        _in_range(s, "sensitivity_v_per_mps", self.sensitivity_v_per_mps, 0.0, 1e3, lo_open=True)
        _in_range(s, "highpass_hz", self.highpass_hz, 0.0, 50.0)
        _in_range(s, "noise_v_rms", self.noise_v_rms, 0.0, 10.0)
        _in_range(s, "added_mass_kg", self.added_mass_kg, 0.0, 1.0)


@dataclass(frozen=True)
class StrainGaugeConfig:
    """Root strain gauge, quarter bridge and amplifier.

    Attributes
    ----------
    x_m, y_m : float
        Gauge position, m (near the root chord, on the clamp's mid-point).
    angle_deg : float
        Gauge axis measured from the x axis, deg (90: spanwise, reads root bending).
    gauge_factor : float
        Strain gauge factor.
    bridge_excitation_v : float
        Bridge excitation, V.
    amplifier_gain : float
        Amplifier voltage gain.
    noise_v_rms : float
        Output noise, V rms.
    drift_v_per_s : float
        Slow random-walk drift of the output, V/sqrt(s) scale.
    """

    x_m: float = 0.1905
    y_m: float = 0.02
    angle_deg: float = 90.0
    gauge_factor: float = 2.0
    bridge_excitation_v: float = 5.0
    amplifier_gain: float = 1000.0
    noise_v_rms: float = 2e-3
    drift_v_per_s: float = 2e-4

    def __post_init__(self) -> None:
        s = "instruments.strain_gauge"
        _in_range(s, "x_m", self.x_m)
        _in_range(s, "y_m", self.y_m)
        _in_range(s, "angle_deg", self.angle_deg, -360.0, 360.0)
        _in_range(s, "gauge_factor", self.gauge_factor, 0.0, 100.0, lo_open=True)
        _in_range(s, "bridge_excitation_v", self.bridge_excitation_v, 0.0, 50.0, lo_open=True)
        _in_range(s, "amplifier_gain", self.amplifier_gain, 0.0, 1e6, lo_open=True)
        _in_range(s, "noise_v_rms", self.noise_v_rms, 0.0, 10.0)
        _in_range(s, "drift_v_per_s", self.drift_v_per_s, 0.0, 1.0)


@dataclass(frozen=True)
class DaqConfig:
    """Digitiser of the DAQ card.

    Attributes
    ----------
    sample_rate_hz : float
        Fixed sample rate, Hz (2 kHz).
    range_v : float
        Input range +/- range_v, V.
    bits : int
        Converter resolution, bits.
    block_samples : int
        Samples per published block.
    """

    sample_rate_hz: float = 2000.0
    range_v: float = 10.0
    bits: int = 16
    block_samples: int = 200

    def __post_init__(self) -> None:
        _in_range("instruments.daq", "sample_rate_hz", self.sample_rate_hz, 10.0, 1e6)
        _in_range("instruments.daq", "range_v", self.range_v, 0.0, 1e3, lo_open=True)
        _in_range("instruments.daq", "bits", self.bits, 4, 32)
        _in_range("instruments.daq", "block_samples", self.block_samples, 1, 100000)


@dataclass(frozen=True)
class InstrumentsConfig:
    """The rig's instruments."""

    accelerometer: AccelerometerConfig = field(default_factory=AccelerometerConfig)
    strain_gauge: StrainGaugeConfig = field(default_factory=StrainGaugeConfig)
    daq: DaqConfig = field(default_factory=DaqConfig)


@dataclass(frozen=True)
class ProtectionConfig:
    """Limits past which the node stops the tunnel.

    Attributes
    ----------
    max_tip_deflection_over_h : float
        Largest |tip deflection| / h at which the model is trusted (von Karman needs small slopes).
    """

    max_tip_deflection_over_h: float = 60.0

    def __post_init__(self) -> None:
        _in_range("protection", "max_tip_deflection_over_h", self.max_tip_deflection_over_h, 0.0, 1e4, lo_open=True)


@dataclass(frozen=True)
class NodeConfig:
    """The tunnel node: aerodynamic model, publication rates, speed grid of the discrete systems.

    Attributes
    ----------
    aero_model : str
        ``"full"`` (the vortex lattice, default) or ``"rom"`` (Hall's eigenmode ROM, faster, ~10 s to build).
    truth_rate_hz : float
        Rate of the truth channel (modal coordinates, tip deflection), Hz; must divide the DAQ rate (the
        truth is the DAQ-resampled state, decimated). 200 Hz resolves the flutter modes (7.5-35 Hz).
    state_rate_hz : float
        Rate of the tunnel-state messages, Hz (10 Hz: one per default DAQ block of 200 samples at 2 kHz);
        the state period must be a whole number of DAQ samples.
    speed_quantum_mps : float
        Grid on which the discrete system is built while the fan changes speed, m/s: the aerodynamic step
        is rebuilt whenever the lagged fan speed has moved by one quantum, and the fan's exact speed is used
        once it is within half a quantum of the set point. Building a system costs ~20 ms, so a fan ramping
        at 26 m/s^2 (52 m/s over tau = 2 s) at a 0.25 m/s quantum costs ~10 builds per 0.1 s block; the
        dynamic pressure is then within +/- 1 % of the lagged fan's during the ramp and exact at the dwell.
    """

    aero_model: str = "full"
    truth_rate_hz: float = 200.0
    state_rate_hz: float = 10.0
    speed_quantum_mps: float = 0.25

    def __post_init__(self) -> None:
        _one_of("node", "aero_model", self.aero_model, ("full", "rom"))
        _in_range("node", "truth_rate_hz", self.truth_rate_hz, 0.0, 1e5, lo_open=True)
        _in_range("node", "state_rate_hz", self.state_rate_hz, 0.0, 1e4, lo_open=True)
        _in_range("node", "speed_quantum_mps", self.speed_quantum_mps, 0.0, 5.0, lo_open=True)


@dataclass(frozen=True)
class SimConfig:
    """The whole configuration: plate, aerodynamics, tunnel, instruments."""

    planform: PlanformConfig = field(default_factory=PlanformConfig)
    material: MaterialConfig = field(default_factory=MaterialConfig)
    mesh: MeshConfig = field(default_factory=MeshConfig)
    structure: StructureConfig = field(default_factory=StructureConfig)
    aero: AeroConfig = field(default_factory=AeroConfig)
    flow: FlowConfig = field(default_factory=FlowConfig)
    tunnel: TunnelConfig = field(default_factory=TunnelConfig)
    mount: MountConfig = field(default_factory=MountConfig)
    instruments: InstrumentsConfig = field(default_factory=InstrumentsConfig)
    protection: ProtectionConfig = field(default_factory=ProtectionConfig)
    node: NodeConfig = field(default_factory=NodeConfig)

    def __post_init__(self) -> None:
        _check_all_finite(self, "")
        _check_node_rates(self.node, self.instruments.daq)
        verts = self.planform.vertices_m()
        for key, sensor in (
            ("instruments.accelerometer", self.instruments.accelerometer),
            ("instruments.strain_gauge", self.instruments.strain_gauge),
        ):
            if not _point_in_polygon(sensor.x_m, sensor.y_m, verts):
                raise ConfigError(
                    f"{key}.x_m",
                    f"sensor position ({sensor.x_m}, {sensor.y_m}) m is outside the planform {verts}",
                )

    def replace(self, **sections: Any) -> "SimConfig":
        """Return a copy with whole sections replaced (``cfg.replace(structure=StructureConfig(...))``)."""
        return dataclasses.replace(self, **sections)


def _check_all_finite(obj: Any, prefix: str) -> None:
    """Raise :class:`ConfigError` naming the first float of ``obj`` (nested dataclasses, tuples) that is not finite.

    The sections check their own ranges; this is the guarantee that holds for every float, including those a
    section has no range for, so that no nan or inf reaches the model.
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            if f.name.startswith("_"):
                continue
            _check_all_finite(getattr(obj, f.name), f"{prefix}.{f.name}" if prefix else f.name)
    elif isinstance(obj, (tuple, list)):
        for i, v in enumerate(obj):
            _check_all_finite(v, f"{prefix}[{i}]")
    elif isinstance(obj, float) and not math.isfinite(obj):
        raise ConfigError(prefix, f"must be finite, got {short_repr(obj)}")


def _divisor_rates(daq: DaqConfig, limit: int = 6) -> str:
    """The first ``limit`` rates ``fs / k`` (Hz) with ``k`` a divisor of the DAQ block, for a message."""
    rates = [daq.sample_rate_hz / k for k in range(1, daq.block_samples + 1) if daq.block_samples % k == 0]
    shown = ", ".join(f"{r:g}" for r in rates[:limit])
    return shown + (", ..." if len(rates) > limit else "")


def _decimation(fs_hz: float, rate_hz: float) -> int | None:
    """``fs / rate`` when it is a whole number >= 1, else None."""
    ratio = fs_hz / rate_hz
    k = int(round(ratio))
    return k if k >= 1 and abs(ratio - k) <= 1e-9 * max(1.0, ratio) else None


def _check_node_rates(node: NodeConfig, daq: DaqConfig) -> None:
    """The node's truth and state rates against the DAQ: whole decimations (the rig resamples by decimating).

    Raises
    ------
    ConfigError
        ``node.truth_rate_hz`` not ``fs / k`` with ``k`` dividing ``instruments.daq.block_samples``, or
        ``node.state_rate_hz`` not ``fs / k`` for a whole ``k``.
    """
    fs = daq.sample_rate_hz
    k = _decimation(fs, node.truth_rate_hz)
    if k is None or daq.block_samples % k:
        raise ConfigError("node.truth_rate_hz",
                          f"{node.truth_rate_hz!r} Hz is not the DAQ rate instruments.daq.sample_rate_hz = {fs:g} Hz "
                          f"divided by a divisor of instruments.daq.block_samples = {daq.block_samples} "
                          f"(allowed: {_divisor_rates(daq)} Hz)")
    if _decimation(fs, node.state_rate_hz) is None:
        raise ConfigError("node.state_rate_hz",
                          f"{node.state_rate_hz!r} Hz is not the DAQ rate instruments.daq.sample_rate_hz = {fs:g} Hz "
                          f"divided by a whole number (e.g. {fs:g}, {fs / 2:g}, {fs / 200:g} Hz)")
