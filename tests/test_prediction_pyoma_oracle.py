"""pyoma-2's SSI-cov as an oracle for analysis.prediction's identification, on the shipped real recording.

pyoma-2 is a test extra (``pip install pyoma-2``); the test is skipped with that reason when it is absent. Its
``SSI`` class always discards negative-damping poles (hard criteria), so its functional API is called with
``HC=False`` on the same conditioned channels (decimated to 200 Hz, 20 block rows) with its own first-order
uncertainty (Reynders et al. 2008, ``calc_unc=True``). Measured on the sample's five dwells at 44-52 m/s, the
flutter mode (23.9-25.6 Hz): frequency within 0.8 %, damping within 0.002 absolute. The damping sds: the
bootstrap's over pyoma-2's first-order one is 1.3, 1.6 and 2.4 at 44, 46 and 48 m/s (0.0063/0.0047,
0.0041/0.0026, 0.0095/0.0039) and 0.14 and 0.38 at 50 and 52 m/s (0.0026/0.0183, 0.0010/0.0026). The model's
U_f is 44.1 m/s: every dwell but the first is past flutter, a limit cycle, not the linear stochastic system
either method assumes, and the two sds part there.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

ssi = pytest.importorskip("pyoma2.functions.ssi", reason="pyoma-2 not installed (pip install pyoma-2: a test extra)")

from analysis.calibration.io import load_calibration  # noqa: E402
from analysis.inputs.daq_input import load_recordings  # noqa: E402
from analysis.prediction.identify import condition_channels, identify_dwell  # noqa: E402
from analysis.prediction.recording import dwell_channels  # noqa: E402
from analysis.processing.segmentation import find_dwells  # noqa: E402

SAMPLE = Path(__file__).resolve().parents[1] / "recordings" / "samples" / "alpha0-onset"


def test_the_flutter_mode_agrees_with_pyoma2_ssi_cov():
    logging.getLogger("pyoma2").setLevel(logging.WARNING)
    rec = load_recordings(str(SAMPLE / "recording.mcap"), None)[0]
    cal = load_calibration(SAMPLE / "calibration.json")
    rows = []
    for d in find_dwells(rec.tunnel, rec.events, 5.0, min_duration_s=4.0):
        y, fs = dwell_channels(rec, cal, d)
        mine = identify_dwell(y, fs, d.speed_set_mps, d.alpha_deg, 1.225, stability=False, envelope=False)
        m = min(mine.modes, key=lambda m: abs(m.frequency_hz - 24.0))
        yc, rate = condition_channels(y, fs)
        h, t = ssi.build_hank(Y=yc.T, Yref=yc.T, br=20, method="cov", calc_unc=True, nb=20)
        obs, a, c, _ = ssi.SSI_fast(h, 20, 38, step=2)
        fn, xi, _, _, fn_sd, xi_sd, _ = ssi.SSI_poles(obs, a, c, 38, 1.0 / rate, step=2, HC=False, calc_unc=True,
                                                     H=h, T=t)
        col = min(m.order, 38) // 2  # pyoma's columns: orders 0, 2, 4, ...
        k = int(np.nanargmin(np.abs(fn[:, col] - m.frequency_hz)))
        rows.append((d.speed_set_mps, m.frequency_hz, fn[k, col], m.damping_ratio, xi[k, col], m.damping_ratio_sd,
                     xi_sd[k, col]))
    print("\n U m/s | f mine, pyoma Hz | zeta mine, pyoma | sd mine, pyoma")
    for r in rows:
        print(" %5.1f | %.3f %.3f | %.4f %.4f | %.4f %.4f" % r)
    arr = np.array(rows)
    assert len(rows) >= 4
    assert np.all(np.abs(arr[:, 1] / arr[:, 2] - 1.0) < 0.015)
    assert np.all(np.abs(arr[:, 3] - arr[:, 4]) < 0.01)
    linear = arr[:, 0] < 50.0
    ratio = arr[linear, 5] / arr[linear, 6]
    assert linear.sum() >= 3 and np.all((ratio > 1 / 3) & (ratio < 3))
