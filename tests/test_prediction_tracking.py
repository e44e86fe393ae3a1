"""Modes tracked across dwells: a scattering heavily damped mode, a split pole and a spurious pole."""

from __future__ import annotations

import numpy as np

from analysis.prediction import DwellIdentification, IdentifiedMode
from analysis.prediction.identify import dynamic_pressure_pa
from analysis.prediction.tracking import coalescing_partner, critical_track, fill_track, track_modes


def _m(f, z, f_sd, z_sd, shape):
    s = np.asarray(shape, dtype=complex)
    return IdentifiedMode(f, z, f_sd, z_sd, s / np.linalg.norm(s), 20, 10)


def test_the_flutter_mode_stays_one_track_and_the_bending_mode_is_its_partner():
    rng = np.random.default_rng(4)
    speeds = np.arange(20.0, 42.0, 2.0)
    dwells = []
    for k, u in enumerate(speeds):
        f_bend = 8.5 + 0.17 * (u - 20) + rng.normal(0, 0.8)  # rises 8.5 -> 12 Hz, scatters by ~1 Hz
        f_crit = 29.0 - 0.22 * (u - 20)  # falls 29 -> 24.6 Hz
        modes = [_m(f_bend, 0.25, 0.45, 0.05, (0.8, 0.6)), _m(f_crit, 0.05, 0.2, 0.008, (0.6, -0.8)),
                 _m(72.0, 0.04, 0.4, 0.006, (1.0, 0.2))]
        if k == 3:  # a spurious growing pole between the critical mode and the third mode
            modes.append(_m(35.0, -0.10, 0.7, 0.04, (0.65, -0.75)))
        if k == 5:  # the critical mode split into two poles
            modes.append(_m(f_crit - 2.6, 0.04, 0.8, 0.03, (0.6, -0.8)))
        dwells.append(DwellIdentification(float(u), 0.0, dynamic_pressure_pa(1.225, u), 30.0,
                                          tuple(sorted(modes, key=lambda m: m.frequency_hz))))
    tracks = track_modes(dwells)
    crit = critical_track(tracks)
    assert crit is not None and crit.present.all()
    assert np.allclose(crit.values("frequency_hz"), 29.0 - 0.22 * (speeds - 20))
    partner = coalescing_partner(tracks, crit)
    assert partner is not None and 7.0 < partner.mean_frequency_hz < 13.0
    assert partner.present.sum() >= 6  # measured 8 of 11: the scatter breaks it now and then
    filled = fill_track(partner, dwells, exclude=crit)
    assert filled.present.all() and np.all(filled.values("frequency_hz") < 14.0)
