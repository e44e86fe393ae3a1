"""Signal processing of the recorded sweeps.

:mod:`.conditioning` (volts -> velocity -> displacement, strain -> static deflection), :mod:`.segmentation`
(settled dwells), :mod:`.spectra` (spectra, peaks, harmonics), :mod:`.lco` (per-dwell amplitude, frequency,
LCO/buffeting decision), :mod:`.damping` (damping from the random response), :mod:`.onset` (flutter onset per
angle).
"""

__all__: list[str] = []
