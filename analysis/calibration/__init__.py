"""Calibration of the instruments as the lab did it.

:mod:`.factors` computes the accelerometer sensitivity (piston) and the strain-to-tip-deflection factor (static
load) with their uncertainties; :mod:`.records` finds the fixture records in a recording from its events;
:mod:`.io` reads and writes the calibration file (JSON).
"""

__all__: list[str] = []
