"""What the controller decides: the `Controller` interface, the adaptive laws
(eqs. 10-13), force distribution (eqs. 11, 14-15), reference trajectories and
their compiled kernels."""
