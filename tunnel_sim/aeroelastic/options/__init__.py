"""The aerodynamic options (vortex lift, deformed static lattice, geometric march) and the assembly of a setup
from a configuration (build: the system with its options, the ROM source handed in)."""

__all__: list[str] = []
