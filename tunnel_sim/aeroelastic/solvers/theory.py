"""The whole theoretical data set of the paper: flutter boundary versus angle, LCO maps versus speed.

Pure computation with a progress callback; ``tunnel-sim theory`` writes it as JSON and plots, and the
analysis overlays it on experiment.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Callable, Sequence

import numpy as np

from tunnel_sim.aeroelastic.options.build import AeroelasticSetup
from tunnel_sim.aeroelastic.solvers.flutter import find_flutter, find_flutter_refined
from tunnel_sim.aeroelastic.model.roots import growing_roots_above, unstable_roots_above
from tunnel_sim.aeroelastic.model.static import StaticDivergence

__all__ = ["FlutterRecord", "LcoRecord", "gauge_axis_curvature", "strain_static_correction", "flutter_record", "flutter_boundary", "lco_map", "theory_dataset"]


@dataclass(frozen=True)
class FlutterRecord:
    """Flutter at one angle and in-plane condition (JSON keys fixed: scripts read them).

    ``flutter_speed_mps``, ``flutter_frequency_hz`` and ``static_tip_deflection_over_h`` are nan (null in
    JSON) unless ``status == "found"``. ``max_frequency_hz`` is the upper end of the searched band (None:
    all roots); ``excluded_roots`` lists the growing roots at or above it at the reported speed (the
    flutter speed, else the lowest searched speed), each ``{"frequency_hz", "growth_rate_per_s"}``.
    """

    alpha_deg: float
    inplane_bc: str
    model: str
    modal_damping: float
    flutter_speed_mps: float
    flutter_frequency_hz: float
    static_tip_deflection_over_h: float
    status: str
    speed_tolerance_mps: float
    mode_participation: list[float]
    guide_flutter_speed_mps: float | None = None
    guide_flutter_frequency_hz: float | None = None
    max_frequency_hz: float | None = None
    excluded_roots: list[dict[str, float]] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


_LCO_THRESHOLD_OVER_H = 0.05
"""A settled oscillation larger than this (half peak-to-peak, thicknesses) counts as a limit cycle; below it
the disturbance has decayed (below flutter) and the record's amplitude is 0 and its frequency undefined."""


@dataclass(frozen=True)
class LcoRecord:
    """A time-marched response at one speed and angle (JSON keys fixed).

    ``status`` is ``"lco"`` (settled limit cycle), ``"decayed"`` (below flutter: amplitude 0, no frequency),
    ``"growing"`` (not settled by the end of the run) or ``"diverged: ..."``.

    ``amplitude_over_h``, ``mean_over_h`` and ``frequency_hz`` are the tip's (the tip vertex, ``tip_point_m``
    of the data set); ``amplitude_tip_over_h`` repeats the amplitude under a name that says where. The
    ``*_at_point*`` keys are the same run's response at ``point_m`` (an instrument's position; the data set's
    ``point_label`` names it), and ``tip_over_point_ratio`` is the tip's amplitude over the point's: the
    model's factor from a measurement at the point to the tip for this LCO's shape (null when no LCO).

    ``strain_static_correction`` is the model's factor from a strain-gauge static tip estimate calibrated
    with a tip point load to the tip deflection under this run's (mean, aerodynamic) load:
    ``(w_tip / kappa_g)_aero / (w_tip / kappa_g)_tip load``, ``kappa_g`` the curvature along the gauge axis
    at the gauge (:func:`strain_static_correction`); null when the mean deflection is too small to define it.
    """

    alpha_deg: float
    speed_mps: float
    amplitude_over_h: float
    mean_over_h: float
    frequency_hz: float
    harmonics: dict[str, float]
    settled: bool
    static_tip_deflection_over_h: float
    model: str
    status: str = "lco"
    amplitude_tip_over_h: float = float("nan")
    point_m: list[float] | None = None
    amplitude_at_point_over_h: float = float("nan")
    mean_at_point_over_h: float = float("nan")
    frequency_at_point_hz: float = float("nan")
    static_deflection_at_point_over_h: float = float("nan")
    tip_over_point_ratio: float = float("nan")
    strain_static_correction: float = float("nan")

    def to_dict(self) -> dict:
        return asdict(self)


def gauge_axis_curvature(setup: AeroelasticSetup) -> np.ndarray:
    """Curvature along the configured strain gauge's axis at the gauge, per unit modal coordinate, shape (n,).

    ``kappa_g = w_xx cos^2 theta + w_yy sin^2 theta + 2 w_xy sin theta cos theta`` (1/m per m sqrt(kg)); the
    gauge's surface strain is ``-(h/2) kappa_g . q``.
    """
    g = setup.cfg.instruments.strain_gauge
    ev = setup.structure.evaluate(np.array([[g.x_m, g.y_m]]))
    th = np.radians(g.angle_deg)
    c, s = np.cos(th), np.sin(th)
    return ev.d2w_dx2[0] * c * c + ev.d2w_dy2[0] * s * s + 2.0 * ev.d2w_dxdy[0] * s * c


def strain_static_correction(setup: AeroelasticSetup, q_modal: np.ndarray, min_tip_over_h: float = 0.5) -> float:
    """The model's correction of a tip-point-load strain calibration for a deflected state ``q_modal``.

    The calibration factor holds for the tip load's shape, ``q ~ phi_tip / omega^2`` (linear); under another
    load the tip deflection per unit gauge strain differs. Returns
    ``(w_tip / kappa_g . q)_q / (w_tip / kappa_g . q)_tip load`` (multiply the strain estimate by it), or nan
    when the tip deflection of ``q_modal`` is below ``min_tip_over_h`` thicknesses (the ratio of two small
    numbers).

    Parameters
    ----------
    setup : AeroelasticSetup
    q_modal : ndarray, shape (n,)
        Modal state (e.g. an LCO's window mean), m sqrt(kg).
    min_tip_over_h : float
        Smallest tip deflection the ratio is formed for, thicknesses.
    """
    kap = gauge_axis_curvature(setup)
    phi = setup.tip_mode_values
    q = np.asarray(q_modal, dtype=float)
    w = float(phi @ q)
    if abs(w) < min_tip_over_h * setup.cfg.material.thickness_m or float(kap @ q) == 0.0:
        return float("nan")
    q_tl = phi / setup.structure.omega_rad_s**2
    return (w / float(kap @ q)) / (float(phi @ q_tl) / float(kap @ q_tl))


def _nan_to_none(x: float) -> float | None:
    return None if not np.isfinite(x) else float(x)


def flutter_record(
    setup: AeroelasticSetup,
    alpha_deg: float,
    inplane_bc: str | None = None,
    modal_damping: float | None = None,
    aero_model: str = "full",
    speed_range_mps: tuple[float, float] = (5.0, 150.0),
    grid_step_mps: float = 2.0,
    tol_mps: float = 1e-3,
    max_frequency_hz: float | None = None,
) -> FlutterRecord:
    """Flutter speed and frequency at one angle (the full lattice is bracketed with the ROM first).

    ``max_frequency_hz`` restricts the search to roots below that frequency (see
    :func:`tunnel_sim.aeroelastic.solvers.flutter.growth_rate`).
    """
    bc = setup.cfg.structure.inplane_bc if inplane_bc is None else inplane_bc
    zeta = setup.cfg.structure.modal_damping if modal_damping is None else modal_damping
    alpha = np.radians(alpha_deg)
    h = setup.cfg.material.thickness_m
    guide = None
    if aero_model == "full":
        full = setup.model("full", bc, zeta)
        rom = setup.model("rom", bc, zeta)
        fp, guide = find_flutter_refined(full, rom, alpha, speed_range_mps, grid_step_mps, tol_mps=tol_mps,
                                         max_frequency_hz=max_frequency_hz)
    else:
        fp = find_flutter(setup.model(aero_model, bc, zeta), alpha, speed_range_mps, grid_step_mps, tol_mps,
                          max_frequency_hz=max_frequency_hz)
    tip = float(setup.tip_mode_values @ fp.static.q) / h if fp.static is not None else 0.0
    excluded: list[dict[str, float]] = []
    if max_frequency_hz is not None:
        at = fp.speed_mps if fp.status == "found" else speed_range_mps[0]
        static = fp.static if fp.status == "found" else None
        if fp.status == "found" and fp.roots_at_flutter is not None:  # the tracked search solved there already
            roots = growing_roots_above(fp.roots_at_flutter, max_frequency_hz)
        else:
            try:
                roots = unstable_roots_above(setup.model(aero_model, bc, zeta), at, max_frequency_hz, alpha, static)
            except StaticDivergence:
                roots = []
        excluded = [{"frequency_hz": f, "growth_rate_per_s": g} for f, g in roots]
    return FlutterRecord(
        float(alpha_deg),
        bc,
        aero_model,
        float(zeta),
        float(fp.speed_mps),
        float(fp.frequency_hz),
        tip if fp.status == "found" else float("nan"),
        fp.status,
        tol_mps,
        [float(x) for x in fp.mode_participation],
        None if guide is None else _nan_to_none(guide.speed_mps),
        None if guide is None else _nan_to_none(guide.frequency_hz),
        None if max_frequency_hz is None else float(max_frequency_hz),
        excluded,
    )


def flutter_boundary(
    setup: AeroelasticSetup,
    alphas_deg: Sequence[float],
    inplane_bcs: Sequence[str] = ("zero", "full"),
    aero_model: str = "full",
    progress: Callable[[str], None] | None = None,
    **kwargs,
) -> list[FlutterRecord]:
    """Flutter records for every (in-plane condition, angle)."""
    out = []
    for bc in inplane_bcs:
        for a in alphas_deg:
            out.append(flutter_record(setup, a, bc, aero_model=aero_model, **kwargs))
            if progress is not None:
                progress(f"flutter {bc} {a:g} deg")
    return out


def lco_map(
    setup: AeroelasticSetup,
    alphas_deg: Sequence[float],
    speeds_mps: Sequence[float],
    aero_model: str = "rom",
    inplane_bc: str | None = None,
    duration_s: float = 6.0,
    window_s: float = 2.0,
    progress: Callable[[str], None] | None = None,
    point_m: Sequence[float] | None = None,
) -> list[LcoRecord]:
    """Time-marched LCO amplitude, mean, frequency and harmonics on a (angle, speed) grid.

    At the tip, and also at ``point_m`` ((x, y), m; default the tip) from the same runs.
    """
    from tunnel_sim.aeroelastic.solvers.lco import simulate_lco  # the marcher (numba) only where it marches: not for flutter
    from tunnel_sim.aeroelastic.marchers.marching import NewtonDivergence

    model = setup.model(aero_model, inplane_bc)
    h = setup.cfg.material.thickness_m
    point = np.asarray(setup.tip_point_m if point_m is None else point_m, dtype=float)
    point_values = setup.mode_values_at(point)
    point_list = [float(point[0]), float(point[1])]
    nan = float("nan")
    out = []
    for a in alphas_deg:
        for u in speeds_mps:
            try:
                r = simulate_lco(model, setup.tip_mode_values, h, float(u), np.radians(a), duration_s, window_s,
                                 point_mode_values=point_values, point_m=point)
                m, pm = r.metrics, r.point_metrics
                assert pm is not None
                if m.amplitude_over_h < _LCO_THRESHOLD_OVER_H:
                    amp, freq, harm, status = 0.0, nan, {"2": nan, "3": nan}, "decayed"
                    amp_p, freq_p, ratio = 0.0, nan, nan
                else:
                    amp, freq = m.amplitude_over_h, m.frequency_hz
                    harm = {str(k): float(v) for k, v in m.harmonics.items()}
                    status = "lco" if m.settled else "growing"
                    amp_p, freq_p, ratio = pm.amplitude_over_h, pm.frequency_hz, r.tip_over_point_amplitude_ratio
                corr = strain_static_correction(setup, r.q_mean_window) if r.q_mean_window is not None else nan
                out.append(LcoRecord(float(a), float(u), amp, m.mean_over_h, freq, harm, m.settled,
                                     r.static_tip_over_h, aero_model, status, amp, point_list, amp_p, pm.mean_over_h,
                                     freq_p, r.static_point_over_h, ratio, corr))
            except NewtonDivergence as exc:
                out.append(LcoRecord(float(a), float(u), nan, nan, nan, {}, False, nan, aero_model, f"diverged: {exc}",
                                     point_m=point_list))
            if progress is not None:
                progress(f"LCO {a:g} deg {u:g} m/s")
    return out


def theory_dataset(
    setup: AeroelasticSetup,
    alphas_deg: Sequence[float],
    speeds_mps: Sequence[float],
    flutter_model: str = "full",
    lco_model: str = "rom",
    inplane_bc: str | None = None,
    duration_s: float = 6.0,
    progress: Callable[[str], None] | None = None,
    point_m: Sequence[float] | None = None,
    point_label: str = "tip",
    sweep_model: str | None = None,
) -> dict:
    """The theory data set: flutter for both in-plane conditions at every angle, LCO on the grid.

    With ``sweep_model`` (``"rom"`` or ``"full"``) also ``"root_sweeps"``: per angle the structural roots
    tracked over ``speeds_mps`` (:func:`tunnel_sim.aeroelastic.model.roots.root_sweep`), the V-g and V-f curves
    the analysis sets identified modes beside (``{"alpha_deg", "model", "inplane_bc", "modal_damping",
    "sweep": {"speeds_mps", "frequency_hz", "damping_ratio", "damping_per_s"}}``).

    The LCO is taken at the tip and at ``point_m`` ((x, y), m; default the tip), named ``point_label``
    (e.g. ``"accelerometer"``: the campaign asks for the recording's accelerometer position).

    Returns
    -------
    dict
        ``{"flutter": [FlutterRecord dicts], "lco": [LcoRecord dicts], "frequencies_hz": [...],
        "tip_point_m": [x, y], "point_m": [x, y], "point_label": str, "flutter_model": str, "lco_model": str,
        "config_toml": str}`` (the JSON that ``tunnel-sim theory`` writes).
    """
    from tunnel_sim.config_toml import dump_toml

    flutter = flutter_boundary(setup, alphas_deg, ("zero", "full"), aero_model=flutter_model, progress=progress)
    lco = lco_map(setup, alphas_deg, speeds_mps, aero_model=lco_model, inplane_bc=inplane_bc,
                  duration_s=duration_s, progress=progress, point_m=point_m)
    point = setup.tip_point_m if point_m is None else point_m
    sweeps = []
    if sweep_model is not None:
        from tunnel_sim.aeroelastic.model.roots import root_sweep

        model = setup.model(sweep_model, inplane_bc)
        for alpha in alphas_deg:
            sw = root_sweep(model, np.asarray(speeds_mps, dtype=float), np.radians(alpha))
            sweeps.append({"alpha_deg": float(alpha), "model": sweep_model,
                           "inplane_bc": inplane_bc or setup.cfg.structure.inplane_bc,
                           "modal_damping": float(setup.cfg.structure.modal_damping),
                           "sweep": {"speeds_mps": [float(u) for u in sw.speeds_mps],
                                     "frequency_hz": sw.frequency_hz.tolist(),
                                     "damping_ratio": sw.damping_ratio.tolist(),
                                     "damping_per_s": sw.lam.real.tolist()}})
            if progress is not None:
                progress(f"root sweep alpha {alpha:g}")
    out = {
        "flutter": [r.to_dict() for r in flutter],
        "lco": [r.to_dict() for r in lco],
        "frequencies_hz": [float(f) for f in setup.structure.frequencies_hz],
        "tip_point_m": [float(x) for x in setup.tip_point_m],
        "point_m": [float(x) for x in point],
        "point_label": point_label if point_m is not None else "tip",
        "flutter_model": flutter_model,
        "lco_model": lco_model,
        "config_toml": dump_toml(setup.cfg),
    }
    if sweep_model is not None:
        out["root_sweeps"] = sweeps
    return out
