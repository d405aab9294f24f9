"""What the world is: planar arms, the payload, the cooperative system and its
dynamics (eq. 9), the paper's closed forms (Appendix A), an independent
Lagrange-multiplier formulation, the paper's Table 1 presets, MJCF export, and
the compiled physics kernels (`dualarm.model.kernels`)."""
