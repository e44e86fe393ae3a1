"""One method's flutter prediction: the result every method of :mod:`analysis.prediction` returns.

Its own module so that the methods (:mod:`~analysis.prediction.envelope`, ...) and the dispatcher
(:mod:`~analysis.prediction.predict`) both use it without importing each other.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FlutterPrediction"]


@dataclass(frozen=True)
class FlutterPrediction:
    """One method's flutter prediction.

    Attributes
    ----------
    method : str
        ``"zimmerman_weissenburger"``, ``"damping_extrapolation"``, ``"arma_jury"`` or ``"noiray_envelope"``.
    flutter_speed_mps : float or None
        None when the method sees no crossing (or had too few dwells).
    interval_90_mps : (float, float) or None
        Two-sided 90 % interval, m/s (None when its upper end is unbounded or nothing was predicted).
    lower_bound_90_mps : float or None
        One-sided 90 % lower bound, m/s, given even without a crossing when the data support one.
    dwells_used : tuple of float
        The dwell speeds fitted, m/s.
    note : str
        Why no crossing, not enough dwells, which dwells were left out ...
    """

    method: str
    flutter_speed_mps: float | None
    interval_90_mps: tuple[float, float] | None
    lower_bound_90_mps: float | None
    dwells_used: tuple[float, ...]
    note: str = ""

    def to_json(self) -> dict:
        """The ``"predictions"`` entry of ``analysis predict-flutter --json``."""
        return {"method": self.method, "flutter_speed_mps": self.flutter_speed_mps,
                "interval_90_mps": None if self.interval_90_mps is None else list(self.interval_90_mps),
                "lower_bound_90_mps": self.lower_bound_90_mps, "dwells_used": list(self.dwells_used),
                "note": self.note}
