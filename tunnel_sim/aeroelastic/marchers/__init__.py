"""Time marching: the compiled marcher (marching + kernels), the options' numpy marchers (option_march,
geometric_march), the response of a march (lco_response), and the node's stepper (chunks at a quantised speed,
with its compiled wash)."""

__all__: list[str] = []
