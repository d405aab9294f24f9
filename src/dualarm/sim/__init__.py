"""How time advances: integrators, the singularity guard and run status, the
open-loop and closed-loop simulators, and the compiled DOP853 integrator."""
