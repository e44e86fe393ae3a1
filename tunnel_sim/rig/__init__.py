"""The rig: tunnel fan and turbulence, instruments, resampling to the DAQ clock, fixtures, protection, and the
rig simulation that composes them with the aeroelastic stepper, block by block (:mod:`.simulation`).

Pure models (arrays in, arrays out, explicit state objects, seeded randomness); the tunnel node wraps the
simulation in Zenoh.
"""

__all__: list[str] = []
