"""The theory data set to overlay on the experiment (from ``tunnel-sim theory --out DIR``).

Read tolerantly, because the analysis only needs a few numbers: every ``*.json`` file of the directory (or the
one file given) is walked, and every JSON object found anywhere in it that has an angle and a speed is taken:

- a **flutter record**: ``alpha_deg`` plus one of ``flutter_speed_mps`` / ``onset_speed_mps`` /
  ``speed_mps`` and optionally ``flutter_frequency_hz`` / ``onset_frequency_hz`` / ``frequency_hz``, without an
  amplitude; an ``inplane_bc`` (``"zero"`` / ``"full"``) or ``label`` key names the curve;
- an **LCO record**: ``alpha_deg``, ``speed_mps`` and ``amplitude_over_h`` (the tip's; optionally
  ``frequency_hz``, and the same run's response at a second point: ``amplitude_at_point_over_h``,
  ``frequency_at_point_hz``, ``tip_over_point_ratio``, with the document's ``point_m`` / ``point_label``
  saying where; ``amplitude_tip_over_h`` is preferred to ``amplitude_over_h`` when both are given).

- a **root sweep** (``tunnel-sim flutter --sweep --json``): ``alpha_deg`` and ``sweep`` = ``{"speeds_mps": [m],
  "frequency_hz": [m][n], "damping_ratio": [m][n]}``, the model's structural roots tracked over speed: the V-g
  and V-f curves the identified modes are set beside (:meth:`TheoryData.modes_at`).

Objects holding parallel lists of those keys (``{"alpha_deg": 2, "speed_mps": [...], "amplitude_over_h":
[...]}``) are expanded element-wise. Anything else is ignored; a directory without any such record is an
error. This reads ``theory.json`` of ``tunnel-sim theory`` (``{"flutter": [FlutterRecord...], "lco":
[LcoRecord...]}``, :mod:`tunnel_sim.aeroelastic.solvers.theory`); non-finite values (no flutter found, a diverged LCO
run) are left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from analysis.inputs.aero_options import aero_options_from_toml
from analysis.inputs.recording import AnalysisInputError
from daq.wire import strict_json

__all__ = ["FlutterCurve", "LcoCurve", "LcoTheoryAt", "RootSweepCurve", "TheoryData", "theory_from_objects",
           "load_theory"]

_FLUTTER_SPEED_KEYS = ("flutter_speed_mps", "onset_speed_mps", "speed_mps")
_FLUTTER_FREQ_KEYS = ("flutter_frequency_hz", "onset_frequency_hz", "frequency_hz")


@dataclass(frozen=True)
class FlutterCurve:
    """Theoretical flutter boundary versus angle: arrays of shape (k,), sorted by angle."""

    label: str
    alpha_deg: np.ndarray
    speed_mps: np.ndarray
    frequency_hz: np.ndarray


@dataclass(frozen=True)
class LcoCurve:
    """Theoretical LCO at one angle versus speed: arrays of shape (k,), sorted by speed.

    ``amplitude_over_h`` and ``frequency_hz`` are at the tip; ``amplitude_at_point_over_h``,
    ``frequency_at_point_hz`` at the data set's ``point_m`` (NaN where not given); ``tip_over_point_ratio``
    the model's tip/point amplitude ratio of each run's LCO shape (NaN where no LCO); ``mean_tip_over_h`` the
    tip's mean deflection over the run's window; ``strain_static_correction`` the model's factor from a
    tip-load-calibrated strain estimate to the tip's static deflection under that run's load (NaN if absent).
    """

    alpha_deg: float
    speed_mps: np.ndarray
    amplitude_over_h: np.ndarray
    frequency_hz: np.ndarray
    amplitude_at_point_over_h: np.ndarray = field(default_factory=lambda: np.zeros(0))
    frequency_at_point_hz: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tip_over_point_ratio: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mean_tip_over_h: np.ndarray = field(default_factory=lambda: np.zeros(0))
    strain_static_correction: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def has_point(self) -> bool:
        """The curve carries the response at the second point."""
        return self.amplitude_at_point_over_h.size == self.speed_mps.size and bool(
            np.any(np.isfinite(self.amplitude_at_point_over_h)))

    def at_point(self) -> "LcoCurve":
        """The same curve with the point's amplitude and frequency in the tip's fields (for the plots)."""
        return LcoCurve(self.alpha_deg, self.speed_mps, self.amplitude_at_point_over_h, self.frequency_at_point_hz,
                        self.amplitude_at_point_over_h, self.frequency_at_point_hz, self.tip_over_point_ratio,
                        self.mean_tip_over_h, self.strain_static_correction)


@dataclass(frozen=True)
class RootSweepCurve:
    """The model's structural roots over speed at one angle (V-g, V-f).

    Attributes
    ----------
    alpha_deg : float
    speeds_mps : ndarray, shape (m,)
        Increasing.
    frequency_hz, damping_ratio : ndarray, shape (m, n)
        Per speed and branch (branch: in-vacuo mode order); the frequency is the damped one, Im(lambda) / 2 pi.
    modal_damping : float or None
        The structural modal damping the model used.
    """

    alpha_deg: float
    speeds_mps: np.ndarray
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    modal_damping: float | None = None

    @property
    def natural_frequency_hz(self) -> np.ndarray:
        """|lambda| / 2 pi = f_d / sqrt(1 - zeta^2), shape (m, n): the undamped natural frequency, the one the
        identification gives (``frequency_hz`` of ``tunnel-sim flutter --sweep`` is the damped Im(lambda) / 2 pi)."""
        z = np.clip(self.damping_ratio, -0.999, 0.999)
        return self.frequency_hz / np.sqrt(1.0 - z ** 2)


@dataclass(frozen=True)
class LcoTheoryAt:
    """The theory's LCO at one angle and speed (interpolated in speed on its curve).

    Attributes
    ----------
    amplitude_tip_over_h, frequency_tip_hz : float
        At the tip.
    amplitude_at_point_over_h, frequency_at_point_hz : float
        At the data set's point (NaN if not given).
    tip_over_point_ratio : float
        The model's tip/point amplitude ratio for the LCO shape, taken at the nearest theory LCO speed of the
        angle when the theory has no LCO at this speed (NaN if it has none at all).
    ratio_speed_mps : float
        The speed the ratio was taken at (NaN if none), m/s.
    mean_tip_over_h : float
        The tip's mean deflection over the theory's window (its static deflection with the LCO), h.
    strain_static_correction : float
        Factor from the strain gauge's tip-load-calibrated static estimate to the tip's static deflection
        under this load (NaN if the theory does not give it).
    """

    amplitude_tip_over_h: float
    frequency_tip_hz: float
    amplitude_at_point_over_h: float
    frequency_at_point_hz: float
    tip_over_point_ratio: float
    ratio_speed_mps: float
    mean_tip_over_h: float = math.nan
    strain_static_correction: float = math.nan


@dataclass(frozen=True)
class TheoryData:
    """Flutter curves (one per in-plane condition / label) and LCO curves (one per angle)."""

    flutter: tuple[FlutterCurve, ...] = ()
    lco: tuple[LcoCurve, ...] = ()
    sources: tuple[str, ...] = field(default_factory=tuple)
    point_m: tuple[float, float] | None = None
    point_label: str | None = None
    lco_model: str | None = None
    flutter_model: str | None = None
    aero_options: tuple[str, ...] | None = None
    sweeps: tuple[RootSweepCurve, ...] = ()

    def sweep_at(self, alpha_deg: float, alpha_tol_deg: float = 0.05) -> RootSweepCurve | None:
        """The root sweep at this angle (None if the theory has none)."""
        for c in self.sweeps:
            if abs(c.alpha_deg - alpha_deg) < alpha_tol_deg:
                return c
        return None

    def modes_at(self, alpha_deg: float, speed_mps: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The model's undamped natural frequencies |lambda| / 2 pi (Hz, like the identification's) and damping
        ratios at this angle and speed, each shape (n,).

        Linear in speed between the sweep's points; None outside its range or without a sweep at the angle.
        """
        c = self.sweep_at(alpha_deg)
        if c is None or c.speeds_mps.size == 0 or not c.speeds_mps[0] - 1e-6 <= speed_mps <= c.speeds_mps[-1] + 1e-6:
            return None
        fn = c.natural_frequency_hz
        f = np.array([np.interp(speed_mps, c.speeds_mps, fn[:, k]) for k in range(fn.shape[1])])
        z = np.array([np.interp(speed_mps, c.speeds_mps, c.damping_ratio[:, k]) for k in range(c.damping_ratio.shape[1])])
        return f, z

    def point_matches(self, position_m: tuple[float, float] | None, tol_m: float = 1e-3) -> bool:
        """The LCO curves carry the response at ``position_m`` (within ``tol_m``)."""
        if position_m is None or self.point_m is None or not any(c.has_point for c in self.lco):
            return False
        return math.hypot(self.point_m[0] - position_m[0], self.point_m[1] - position_m[1]) <= tol_m

    def lco_at(self, alpha_deg: float, speed_mps: float, alpha_tol_deg: float = 0.05) -> LcoTheoryAt | None:
        """The theory's LCO at an angle and speed, linear in speed between its grid points.

        None when the theory has no curve at that angle or the speed is outside the curve's range.
        """
        curves = [c for c in self.lco if abs(c.alpha_deg - alpha_deg) < alpha_tol_deg]
        if not curves:
            return None
        c = curves[0]
        u = c.speed_mps
        if u.size == 0 or not u[0] - 1e-6 <= speed_mps <= u[-1] + 1e-6:
            return None

        def interp(y: np.ndarray) -> float:
            if y.size != u.size:
                return math.nan
            return float(np.interp(speed_mps, u, y)) if u.size > 1 else float(y[0])

        ratio = math.nan
        ratio_speed = math.nan
        if c.tip_over_point_ratio.size == u.size:
            ok = np.isfinite(c.tip_over_point_ratio)
            if np.any(ok):
                uu, rr = u[ok], c.tip_over_point_ratio[ok]
                if uu[0] - 1e-6 <= speed_mps <= uu[-1] + 1e-6:
                    ratio, ratio_speed = float(np.interp(speed_mps, uu, rr)), float(speed_mps)
                else:
                    k = int(np.argmin(np.abs(uu - speed_mps)))
                    ratio, ratio_speed = float(rr[k]), float(uu[k])
        corr = math.nan
        if c.strain_static_correction.size == u.size:
            ok = np.isfinite(c.strain_static_correction)
            if np.any(ok):
                corr = float(np.interp(speed_mps, u[ok], c.strain_static_correction[ok]))
        return LcoTheoryAt(interp(c.amplitude_over_h), interp(c.frequency_hz), interp(c.amplitude_at_point_over_h),
                           interp(c.frequency_at_point_hz), ratio, ratio_speed, interp(c.mean_tip_over_h), corr)

    def flutter_speed_at(self, alpha_deg: float, label: str | None = None) -> float | None:
        """Theoretical flutter speed at ``alpha_deg``, m/s (linear interpolation in angle).

        On the curve ``label``; by default the zero in-plane restraint curve (``"zero"``, the paper's main
        theoretical case and the one its LCO results use) if present, else the first.
        """
        if label is None and any(c.label == "zero" for c in self.flutter):
            label = "zero"
        curves = [c for c in self.flutter if label is None or c.label == label]
        if not curves or curves[0].alpha_deg.size == 0:
            return None
        c = curves[0]
        if c.alpha_deg.size == 1:
            return float(c.speed_mps[0]) if abs(c.alpha_deg[0] - alpha_deg) < 1e-6 else None
        if not c.alpha_deg[0] - 1e-6 <= alpha_deg <= c.alpha_deg[-1] + 1e-6:
            return None
        return float(np.interp(alpha_deg, c.alpha_deg, c.speed_mps))


def _num(obj: dict, keys: tuple[str, ...]) -> Any:
    for k in keys:
        if k in obj and obj[k] is not None:
            return obj[k]
    return None


def _walk(obj: Any) -> Iterator[dict]:
    if isinstance(obj, dict):
        yield obj
        for v in obj.values():
            yield from _walk(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _walk(v)


_RECORD_KEYS = ("alpha_deg", "amplitude_over_h", *_FLUTTER_SPEED_KEYS, *_FLUTTER_FREQ_KEYS)


def _expand(obj: dict) -> Iterator[dict]:
    """Element-wise records of an object with parallel lists of the record keys (scalars broadcast)."""
    lists = {k: v for k, v in obj.items() if k in _RECORD_KEYS and isinstance(v, list) and v
             and all(isinstance(x, (int, float)) or x is None for x in v)}
    if not lists:
        yield obj
        return
    n = min(len(v) for v in lists.values())
    for i in range(n):
        rec = {k: v for k, v in obj.items() if k not in lists}
        rec.update({k: v[i] for k, v in lists.items()})
        yield rec


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _opt(x: Any) -> float:
    return float(x) if _finite(x) else math.nan


def theory_from_objects(objects: list[Any], sources: tuple[str, ...] = ()) -> TheoryData:
    """Build :class:`TheoryData` from parsed JSON documents (see module docstring)."""
    flutter: dict[str, list[tuple[float, float, float]]] = {}
    lco: dict[float, dict[float, tuple[float, ...]]] = {}
    meta: dict[str, Any] = {}
    sweeps: dict[float, RootSweepCurve] = {}
    for doc in objects:
        if isinstance(doc, dict):
            for key in ("point_m", "point_label", "lco_model", "flutter_model"):
                if key in doc and key not in meta and doc[key] is not None:
                    meta[key] = doc[key]
            options = aero_options_from_toml(doc.get("config_toml"))
            if options is not None and "aero_options" not in meta:
                meta["aero_options"] = options
        for obj in _walk(doc):
            if "alpha_deg" not in obj:
                continue
            sweep = _sweep_of(obj)
            if sweep is not None:
                sweeps.setdefault(round(sweep.alpha_deg, 6), sweep)
            for rec in _expand(obj):
                alpha = rec.get("alpha_deg")
                if not _finite(alpha):
                    continue
                if "amplitude_over_h" in rec or "amplitude_tip_over_h" in rec:
                    u = rec.get("speed_mps")
                    a = rec.get("amplitude_tip_over_h") if _finite(rec.get("amplitude_tip_over_h")) else rec.get("amplitude_over_h")
                    if _finite(u) and _finite(a):
                        row = (_opt(a), _opt(rec.get("frequency_hz")), _opt(rec.get("amplitude_at_point_over_h")),
                               _opt(rec.get("frequency_at_point_hz")), _opt(rec.get("tip_over_point_ratio")),
                               _opt(rec.get("mean_over_h")), _opt(rec.get("strain_static_correction")))
                        lco.setdefault(round(float(alpha), 6), {})[float(u)] = row
                        if isinstance(rec.get("model"), str):
                            meta.setdefault("lco_model", rec["model"])
                    continue
                u = _num(rec, _FLUTTER_SPEED_KEYS)
                if not _finite(u):
                    continue
                f = _num(rec, _FLUTTER_FREQ_KEYS)
                label = str(rec.get("inplane_bc", rec.get("label", "theory")))
                if isinstance(rec.get("model"), str):
                    meta.setdefault("flutter_model", rec["model"])
                flutter.setdefault(label, []).append((float(alpha), float(u), float(f) if _finite(f) else math.nan))
    curves = []
    for label, rows in sorted(flutter.items()):
        rows = sorted(set(rows))
        arr = np.array(rows, dtype=float)
        curves.append(FlutterCurve(label, arr[:, 0], arr[:, 1], arr[:, 2]))
    lcos = []
    for alpha, by_speed in sorted(lco.items()):
        speeds = np.array(sorted(by_speed), dtype=float)
        arr = np.array([by_speed[u] for u in sorted(by_speed)], dtype=float)
        lcos.append(LcoCurve(alpha, speeds, *(arr[:, k] for k in range(7))))
    point = meta.get("point_m")
    point_m = (float(point[0]), float(point[1])) if isinstance(point, list) and len(point) == 2 and all(
        _finite(v) for v in point) else None
    return TheoryData(tuple(curves), tuple(lcos), sources, point_m,
                      str(meta["point_label"]) if "point_label" in meta else None,
                      str(meta["lco_model"]) if "lco_model" in meta else None,
                      str(meta["flutter_model"]) if "flutter_model" in meta else None,
                      meta.get("aero_options"), tuple(sweeps[a] for a in sorted(sweeps)))


def _sweep_of(obj: dict) -> RootSweepCurve | None:
    """A :class:`RootSweepCurve` from ``{"alpha_deg", "sweep": {...}}``, None if it is not a well-formed one."""
    sw = obj.get("sweep")
    alpha = obj.get("alpha_deg")
    if not isinstance(sw, dict) or not _finite(alpha):
        return None
    try:
        u = np.asarray(sw.get("speeds_mps"), dtype=float)
        f = np.asarray(sw.get("frequency_hz"), dtype=float)
        z = np.asarray(sw.get("damping_ratio"), dtype=float)
    except (TypeError, ValueError):
        return None
    if u.ndim != 1 or u.size < 2 or f.shape != z.shape or f.ndim != 2 or f.shape[0] != u.size:
        return None
    if not (np.all(np.isfinite(u)) and np.all(np.diff(u) > 0)):
        return None
    zeta = obj.get("modal_damping")
    return RootSweepCurve(float(alpha), u, f, z, float(zeta) if _finite(zeta) else None)


def load_theory(path: str | Path) -> TheoryData:
    """Read the theory data set from a directory of JSON files or one JSON file.

    Raises
    ------
    AnalysisInputError
        If nothing can be read or no flutter/LCO record is found.
    """
    path = Path(path)
    files = sorted(path.glob("*.json")) if path.is_dir() else [path]
    if not files or not all(f.exists() for f in files):
        raise AnalysisInputError(f"{path}: no theory JSON file found")
    docs = []
    for f in files:
        try:
            docs.append(strict_json.load_file(f, "theory JSON"))
        except OSError as exc:
            raise AnalysisInputError(f"{f}: cannot read theory JSON: {exc.strerror or exc}") from None
        except strict_json.JsonInputError as exc:
            raise AnalysisInputError(f"cannot read theory JSON: {exc}") from None
    data = theory_from_objects(docs, tuple(str(f) for f in files))
    if not data.flutter and not data.lco and not data.sweeps:
        raise AnalysisInputError(
            f"{path}: no flutter (alpha_deg + flutter_speed_mps), LCO (alpha_deg + speed_mps + amplitude_over_h) or "
            "root-sweep (alpha_deg + sweep) record in the theory files"
        )
    return data
