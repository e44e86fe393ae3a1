"""What the theory writes: its figures (plots, matplotlib Agg) and its data set's files (theory_outputs:
theory.json and the two plots)."""

__all__: list[str] = []
