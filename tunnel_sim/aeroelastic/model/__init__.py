"""The coupled discrete-time aeroelastic system (Eqs. 15, 17) and what is computed from it alone: the
static equilibrium at an angle of attack, the roots at a speed and over a speed grid, and the matrices the
marchers are handed (march_arguments: built once per system, no numba)."""

__all__: list[str] = []
