"""The paper's experimental figures, from arrays, with the theory beside them (matplotlib, Agg backend).

Every function takes plain arrays / small mappings and returns a :class:`matplotlib.figure.Figure`; nothing
is read or written except by :func:`save_figure`. Markers follow the paper: circle, square, diamond, triangle,
star for alpha = 0, 1, 2, 3, 4 deg; experiment as markers joined by lines, theory as dashed lines.

========================  =====================================================  ================
function                  what                                                   paper
========================  =====================================================  ================
plot_time_histories       tip deflection / h versus time at one speed            Figs. 12, 14
plot_spectra              FFT amplitude of the deflection / h at one speed       Figs. 13, 15
plot_lco_amplitude        LCO amplitude / h versus speed per angle               Figs. 16, 17
plot_normalised_amplitude LCO amplitude / h versus U / U_flutter                 Fig. 18
plot_lco_frequency        LCO frequency versus speed per angle                   Figs. 19, 20
plot_flutter_speed        flutter speed versus angle                             Fig. 10
plot_flutter_frequency    flutter frequency versus angle                         Fig. 11
plot_damping_trend        critical-mode damping versus speed, extrapolated       (beyond the paper)
plot_critical_damping     tracked critical mode's damping with 90 % bars         (beyond the paper)
plot_vg_vf                identified modes beside the model's V-g and V-f        (beyond the paper)
========================  =====================================================  ================
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from analysis.report.figure_data import NormalisedSeries, OnsetData, SpectrumSeries, TimeHistorySeries  # noqa: E402
from analysis.report.theory import FlutterCurve, LcoCurve  # noqa: E402

__all__ = [
    "marker_for",
    "color_for",
    "plot_time_histories",
    "plot_spectra",
    "plot_lco_amplitude",
    "plot_normalised_amplitude",
    "plot_lco_frequency",
    "plot_flutter_speed",
    "plot_flutter_frequency",
    "plot_damping_trend",
    "plot_critical_damping",
    "plot_vg_vf",
    "save_figure",
]

_MARKERS = ("o", "s", "D", "^", "*", "v", "P", "X")


def marker_for(alpha_deg: float) -> str:
    """The paper's marker for an angle (0 deg circle, 1 square, 2 diamond, 3 triangle, 4 star)."""
    k = int(round(alpha_deg))
    return _MARKERS[k % len(_MARKERS)] if abs(alpha_deg - k) < 1e-6 else "x"


def color_for(alpha_deg: float) -> str:
    """One colour per angle, shared by experiment and theory (matplotlib's C0..C9 cycle)."""
    return f"C{int(round(alpha_deg)) % 10}"


def _legend(ax, **kwargs) -> None:
    """A legend only when something is labelled (an empty legend warns)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kwargs)


def _figure(width: float = 6.4, height: float = 4.4) -> tuple[Figure, object]:
    fig = Figure(figsize=(width, height), dpi=110)
    ax = fig.add_subplot(1, 1, 1)
    ax.grid(True, alpha=0.3)
    return fig, ax


def plot_time_histories(series: Sequence[TimeHistorySeries], speed_mps: float, window_s: float = 0.5,
                        where: str = "accelerometer") -> Figure:
    """Dynamic deflection / h at the accelerometer versus time (Figs. 12, 14), over the first ``window_s`` s.

    The integrated accelerometer holds no mean: the strain gauge's static estimate (the tip's, not the
    sensor's) is stated in each legend entry, not added to the curve.
    """
    fig, ax = _figure()
    for s in series:
        sel = s.times_s <= window_s
        static = (f"; static at the tip (strain gauge) {s.static_tip_over_h:+.2g} h"
                  if np.isfinite(s.static_tip_over_h) else "")
        ax.plot(s.times_s[sel], s.dynamic_over_h[sel], lw=1.0, label=s.label + static)
    ax.set_xlabel("time from the dwell's start (s)")
    ax.set_ylabel(f"dynamic deflection at the {where} / h")
    ax.set_title(f"Deflection at the {where} at {speed_mps:.1f} m/s (integrated accelerometer, first {window_s:g} s)",
                 fontsize=9)
    _legend(ax, fontsize=7)
    return fig


def plot_spectra(series: Sequence[SpectrumSeries], speed_mps: float, fmax_hz: float = 100.0,
                 where: str = "accelerometer") -> Figure:
    """Amplitude spectrum of the deflection / h (Figs. 13, 15): a sinusoid of amplitude A h peaks at A.

    Each dwell's peak is marked with its value, and its time-domain cycle amplitude is drawn as a short
    horizontal tick at the peak frequency: a line spread by amplitude or frequency wander peaks below it.
    """
    fig, ax = _figure()
    styles = ("-", "--", ":", "-.")
    for i, s in enumerate(series):
        sel = s.frequencies_hz <= fmax_hz
        (line,) = ax.plot(s.frequencies_hz[sel], s.amplitude_over_h[sel], styles[i % len(styles)], lw=1.0,
                          label=f"{s.label}: FFT peak {s.peak_over_h:.3g} h at {s.peak_frequency_hz:.4g} Hz")
        if np.isfinite(s.cycle_amplitude_over_h):
            ax.plot([s.peak_frequency_hz - 2.0, s.peak_frequency_hz + 2.0], [s.cycle_amplitude_over_h] * 2, "-",
                    lw=2.0, color=line.get_color(), alpha=0.6,
                    label=f"{s.label}: cycle amplitude {s.cycle_amplitude_over_h:.3g} h "
                          f"(band sqrt(2) RMS {s.band_amplitude_over_h:.3g} h)")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(f"amplitude of the deflection at the {where} / h")
    res = f"resolution {series[0].resolution_hz:.3g} Hz" if series else ""
    ax.set_title(f"FFT amplitude at the {where} at {speed_mps:.1f} m/s (Hann, {res}; a sinusoid of amplitude A "
                 "peaks at A)", fontsize=8)
    _legend(ax, fontsize=6)
    return fig


def _per_alpha(ax, data: Mapping[float, tuple[np.ndarray, np.ndarray]], yerr: Mapping[float, np.ndarray] | None = None,
               fmt: str = "-", growing: Mapping[float, np.ndarray] | None = None, label: str = "experiment") -> None:
    """Experiment per angle; dwells flagged in ``growing`` (bool arrays) get a large open ring."""
    flagged = False
    for alpha in sorted(data):
        x, y = data[alpha]
        if np.size(x) == 0:
            continue
        err = None if yerr is None else yerr.get(alpha)
        ax.errorbar(x, y, yerr=err, fmt=fmt, marker=marker_for(alpha), ms=5, lw=1.0, capsize=2, color=color_for(alpha),
                    label=f"{label}, alpha = {alpha:g} deg")
        g = None if growing is None else growing.get(alpha)
        if g is not None and np.size(g) == np.size(x) and np.any(g):
            g = np.asarray(g, dtype=bool)
            ax.plot(np.asarray(x)[g], np.asarray(y)[g], "o", ms=12, mfc="none", mec="k", mew=1.0,
                    label=None if flagged else "still growing (not settled)")
            flagged = True


def _theory_lco(ax, curves: Sequence[LcoCurve], field: str, normalise: Mapping[float, float] | None = None,
                label: str = "theory") -> None:
    for c in curves:
        y = getattr(c, field)
        x = c.speed_mps
        if normalise is not None:
            uf = normalise.get(round(c.alpha_deg, 6))
            if not uf:
                continue
            x = x / uf
        ax.plot(x, y, "--", lw=1.0, marker=marker_for(c.alpha_deg), mfc="none", ms=4, color=color_for(c.alpha_deg),
                label=f"{label}, alpha = {c.alpha_deg:g} deg")


def _buffeting(ax, buffeting: Mapping[float, tuple[np.ndarray, np.ndarray]] | None, what: str) -> None:
    """The dwells without an LCO, as small grey crosses (one legend entry)."""
    labelled = False
    for alpha in sorted(buffeting or {}):
        x, y = (buffeting or {})[alpha]
        if np.size(x):
            ax.plot(x, y, "x", color="0.45", ms=6, label=None if labelled else f"no LCO (buffeting): {what}")
            labelled = True


def plot_lco_amplitude(data: Mapping[float, tuple[np.ndarray, np.ndarray]], theory: Sequence[LcoCurve] = (),
                       where: str = "tip", growing: Mapping[float, np.ndarray] | None = None,
                       experiment_label: str = "experiment", theory_label: str = "theory",
                       spread: Mapping[float, np.ndarray] | None = None,
                       buffeting: Mapping[float, tuple[np.ndarray, np.ndarray]] | None = None) -> Figure:
    """LCO amplitude / h versus speed per angle (Figs. 16, 17): ``{alpha: (speeds_mps, amplitude_over_h)}``.

    ``where`` names the point both sides are taken at (title and axis); ``growing`` flags dwells still growing;
    ``spread`` ({alpha: (n,)}) draws bars of +/- one standard deviation of the envelope over the dwell (the
    legend says so); ``buffeting`` ({alpha: (speeds, amplitude)}) the dwells without an LCO, apart.
    """
    fig, ax = _figure()
    _per_alpha(ax, data, yerr=spread, growing=growing,
               label=experiment_label + (" (bar: +/- 1 std of the envelope over the dwell)" if spread else ""))
    _buffeting(ax, buffeting, "median half peak-to-peak of the random response")
    _theory_lco(ax, theory, "amplitude_over_h", label=theory_label)
    ax.set_xlabel("flow speed U (m/s)")
    ax.set_ylabel(f"LCO amplitude at the {where} / h (half peak-to-peak)")
    ax.set_title(f"LCO deflection magnitude at the {where} versus flow speed")
    _legend(ax, fontsize=7)
    return fig


def plot_normalised_amplitude(series: Sequence[NormalisedSeries], where: str = "accelerometer") -> Figure:
    """LCO amplitude / h versus U / U_flutter (Fig. 18), the same normaliser on both sides.

    Filled markers: the experiment over the model's flutter speed; dashed: the theory over the same speed (the
    legend gives it in m/s). Open markers, dotted: the experiment over its own onset (first LCO dwell), which
    the sweep finds up to one speed step late; drawn for comparison with the paper's normalisation.
    """
    fig, ax = _figure()
    flagged = False
    for s in series:
        col, mk = color_for(s.alpha_deg), marker_for(s.alpha_deg)
        x = s.by_model
        if x is not None and x.size:
            ax.plot(x, s.amplitude_over_h, "-", marker=mk, color=col, ms=5, lw=1.0,
                    label=f"experiment, alpha = {s.alpha_deg:g} deg, U / U_f model ({s.model_flutter_speed_mps:.1f} m/s)")
            if np.any(s.growing):
                ax.plot(x[s.growing], s.amplitude_over_h[s.growing], "o", ms=12, mfc="none", mec="k", mew=1.0,
                        label=None if flagged else "still growing (not settled)")
                flagged = True
        tx = s.theory_by_model
        if tx is not None and tx.size:
            ax.plot(tx, s.theory_amplitude_over_h, "--", lw=1.0, marker=mk, mfc="none", ms=4, color=col,
                    label=f"theory, alpha = {s.alpha_deg:g} deg, U / U_f model ({s.model_flutter_speed_mps:.1f} m/s)")
        xo = s.by_onset
        if xo is not None and xo.size:
            ax.plot(xo, s.amplitude_over_h, ":", marker=mk, mfc="none", color=col, ms=5, lw=1.0,
                    label=f"experiment, alpha = {s.alpha_deg:g} deg, U / U_onset measured ({s.onset_speed_mps:.1f} m/s)")
    ax.set_xlabel("U / U_flutter (the speed each curve is divided by: legend)")
    ax.set_ylabel(f"LCO amplitude at the {where} / h")
    ax.set_title(f"Normalised LCO magnitude at the {where}", fontsize=9)
    _legend(ax, fontsize=6)
    return fig


def plot_lco_frequency(data: Mapping[float, tuple[np.ndarray, np.ndarray]], theory: Sequence[LcoCurve] = (),
                       where: str = "tip", growing: Mapping[float, np.ndarray] | None = None,
                       buffeting: Mapping[float, tuple[np.ndarray, np.ndarray]] | None = None) -> Figure:
    """LCO frequency versus speed per angle (Figs. 19, 20): ``{alpha: (speeds_mps, frequency_hz)}``;
    ``buffeting``: the dwells without an LCO (their dominant frequency), apart."""
    fig, ax = _figure()
    _per_alpha(ax, data, growing=growing)
    _buffeting(ax, buffeting, "dominant frequency of the random response")
    _theory_lco(ax, [c for c in theory if np.any(np.isfinite(c.frequency_hz))], "frequency_hz")
    ax.set_xlabel("flow speed U (m/s)")
    ax.set_ylabel(f"LCO frequency at the {where} (Hz)")
    ax.set_title(f"LCO frequency at the {where} versus flow speed")
    _legend(ax, fontsize=7)
    return fig


def _theory_vs_alpha(ax, theory: Sequence[FlutterCurve], field: str) -> None:
    for i, c in enumerate(theory):
        ax.plot(c.alpha_deg, getattr(c, field), ("s--", "D--", "^--")[i % 3], mfc="none",
                label=f"theory (linear flutter), in-plane {c.label}")


def _alpha_axis(ax, alpha_deg: np.ndarray) -> None:
    """The angle axis in degrees, at least one degree wide (a single angle is not drawn on a 0.1 deg axis), and the
    legend below the axes, where it hides no point."""
    a = np.asarray(alpha_deg, dtype=float)
    if a.size and float(np.ptp(a)) < 1.0:
        ax.set_xlim(float(a.min()) - 0.5, float(a.max()) + 0.5)
    ax.set_xlabel("steady angle of attack alpha (deg)")
    _legend(ax, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=1)


def plot_flutter_speed(data: OnsetData, theory: Sequence[FlutterCurve] = ()) -> Figure:
    """Flutter speed versus angle (Fig. 10): the sweep's onset as the bracket it resolves, and the theory.

    Marker: the first confirmed LCO dwell; its bar runs down to the last stable dwell (the flutter speed lies
    between: the sweep's resolution of one speed step). The subcritical zero-damping estimate is drawn with its
    standard uncertainty.
    """
    fig, ax = _figure()
    ok = np.isfinite(data.onset_speed_mps)
    below = np.where(np.isfinite(data.bracket_below_mps), data.bracket_below_mps, 0.0)
    ax.errorbar(data.alpha_deg[ok], data.onset_speed_mps[ok], yerr=np.vstack([below[ok], np.zeros(int(ok.sum()))]),
                fmt="o-", mfc="none", capsize=4,
                label="experiment: first LCO dwell; bar down to the last stable dwell (flutter lies between)")
    sub = np.isfinite(data.subcritical_mps)
    if np.any(sub):
        err = np.where(np.isfinite(data.subcritical_uncertainty_mps), data.subcritical_uncertainty_mps, 0.0)
        ax.errorbar(data.alpha_deg[sub], data.subcritical_mps[sub], yerr=err[sub], fmt="x:", capsize=3,
                    label="subcritical damping extrapolation (+/- 1 standard uncertainty)")
    _theory_vs_alpha(ax, theory, "speed_mps")
    ax.set_ylabel("flutter speed (m/s)")
    ax.set_title("Flutter velocity versus steady angle of attack", fontsize=9)
    _alpha_axis(ax, data.alpha_deg)
    return fig


def plot_flutter_frequency(data: OnsetData, theory: Sequence[FlutterCurve] = (), where: str = "accelerometer") -> Figure:
    """Flutter frequency versus angle (Fig. 11): the LCO frequency at the onset dwell, and the theory's."""
    fig, ax = _figure()
    ok = np.isfinite(data.onset_frequency_hz)
    ax.plot(data.alpha_deg[ok], data.onset_frequency_hz[ok], "o-", mfc="none",
            label=f"experiment: LCO frequency at the first LCO dwell, at the {where}")
    _theory_vs_alpha(ax, [c for c in theory if np.any(np.isfinite(c.frequency_hz))], "frequency_hz")
    ax.set_ylabel("flutter frequency (Hz)")
    ax.set_title("Flutter frequency versus steady angle of attack", fontsize=9)
    _alpha_axis(ax, data.alpha_deg)
    return fig


def plot_damping_trend(data: Mapping[float, tuple[np.ndarray, np.ndarray]],
                       fits: Mapping[float, tuple[float, float, float | None]] | None = None) -> Figure:
    """Critical-mode damping ratio versus speed per angle, with the zero-damping line fits.

    Parameters
    ----------
    data : {alpha: (speeds_mps, damping_ratio)}
    fits : {alpha: (intercept, slope_per_mps, zero_damping_speed_mps or None)}
    """
    fig, ax = _figure()
    _per_alpha(ax, data, fmt="")
    for alpha, (a, b, u0) in (fits or {}).items():
        if u0 is None or not np.isfinite(a):
            continue
        u = np.asarray(data[alpha][0])
        xs = np.linspace(float(np.min(u)), u0, 20)
        ax.plot(xs, a + b * xs, ":", lw=1.0, color=color_for(alpha))
        ax.plot([u0], [0.0], marker=marker_for(alpha), color=color_for(alpha), mfc="none", ms=8)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("flow speed U (m/s)")
    ax.set_ylabel("critical-mode damping ratio")
    ax.set_title("Subcritical damping from turbulence response, extrapolated to zero")
    _legend(ax, fontsize=7)
    return fig


_Z90 = 1.6448536269514722  # two-sided 90 %: +-1.645 sd


def plot_critical_damping(data: Mapping[float, tuple[np.ndarray, np.ndarray, np.ndarray]],
                          theory: Mapping[float, tuple[np.ndarray, np.ndarray]] | None = None,
                          predictions: Mapping[float, Sequence[tuple[str, float | None, tuple[float, float] | None,
                                                                     float | None]]] | None = None) -> Figure:
    """The tracked critical mode's damping ratio per angle with 90 % error bars, beside the model's, and the
    predicted flutter speeds on the zero line.

    Parameters
    ----------
    data : {alpha: (speeds_mps, damping_ratio, damping_ratio_sd)}
    theory : {alpha: (speeds_mps, model damping ratio of the same branch)}, optional
    predictions : {alpha: [(method, speed_mps or None, interval_90 or None, lower_bound_90 or None)]}, optional
    """
    fig, ax = _figure()
    _per_alpha(ax, {a: (u, z) for a, (u, z, _) in data.items()}, {a: _Z90 * sd for a, (_, _, sd) in data.items()},
               fmt="", label="identified (90 % bars)")
    for alpha, (u, z) in (theory or {}).items():
        ax.plot(u, z, "--", lw=1.0, color=color_for(alpha), label=f"model, alpha = {alpha:g} deg")
    styles = {"zimmerman_weissenburger": ("v", "ZW"), "damping_extrapolation": ("^", "damping fit")}
    for alpha, preds in (predictions or {}).items():
        for method, speed, interval, lower in preds:
            if method not in styles:
                continue
            mk, name = styles[method]
            if speed is not None:
                xerr = None if interval is None else [[speed - interval[0]], [interval[1] - speed]]
                ax.errorbar([speed], [0.0], xerr=xerr, fmt=mk, ms=7, mfc="none", capsize=3, color=color_for(alpha),
                            label=f"{name} prediction (90 %), alpha = {alpha:g} deg")
                if interval is None and lower is not None:
                    ax.plot([lower, speed], [0.0, 0.0], "-", lw=2.0, color=color_for(alpha), alpha=0.5,
                            label=f"{name}: 90 % lower bound (interval unbounded above), alpha = {alpha:g} deg")
            elif lower is not None:
                ax.plot([lower], [0.0], ">", ms=7, color=color_for(alpha), mfc="none",
                        label=f"{name}: no crossing, 90 % lower bound, alpha = {alpha:g} deg")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("flow speed U (m/s)")
    ax.set_ylabel("critical-mode damping ratio")
    ax.set_title("Tracked critical mode (SSI-cov), its 90 % error bars and the predictions")
    _legend(ax, fontsize=6)
    return fig


def plot_vg_vf(alpha_deg: float, identified: Sequence[tuple[float, float, float, float, float]],
               model: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
               max_frequency_hz: float = 100.0) -> Figure:
    """Identified modes beside the model's V-g and V-f curves at one angle.

    Parameters
    ----------
    alpha_deg : float
    identified : sequence of (speed_mps, frequency_hz, frequency_hz_sd, damping_ratio, damping_ratio_sd)
    model : (speeds_mps (m,), frequency_hz (m, n), damping_ratio (m, n)), optional
        The frequency the undamped natural one |lambda| / 2 pi, like the identification's.
    """
    from matplotlib.figure import Figure as _Figure

    fig = _Figure(figsize=(6.4, 7.0))
    ax_g, ax_f = fig.subplots(2, 1, sharex=True)
    if model is not None:
        u, f, z = model
        for k in range(f.shape[1]):
            if np.nanmin(f[:, k]) > max_frequency_hz:
                continue
            ax_g.plot(u, z[:, k], "--", lw=1.0, color=f"C{k % 10}", label=f"model branch {k + 1}")
            ax_f.plot(u, f[:, k], "--", lw=1.0, color=f"C{k % 10}")
    if identified:
        a = np.array(identified, dtype=float)
        ax_g.errorbar(a[:, 0], a[:, 3], yerr=_Z90 * a[:, 4], fmt="o", ms=4, capsize=2, color="k",
                      label="identified (90 % bars)")
        ax_f.errorbar(a[:, 0], a[:, 1], yerr=_Z90 * a[:, 2], fmt="o", ms=4, capsize=2, color="k")
    ax_g.axhline(0.0, color="k", lw=0.8)
    ax_g.set_ylabel("damping ratio")
    ax_g.set_ylim(-0.1, 0.6)
    ax_f.set_ylabel("natural frequency |lambda| / 2 pi (Hz)")
    ax_f.set_ylim(0.0, max_frequency_hz)
    ax_f.set_xlabel("flow speed U (m/s)")
    ax_g.set_title(f"V-g and V-f at alpha = {alpha_deg:g} deg: identified modes and the model")
    _legend(ax_g, fontsize=6)
    return fig


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG to ``path``; returns the path."""
    path = Path(path)
    fig.savefig(path, format="png", bbox_inches="tight")
    return path
