"""How figures name scenario fields: a symbol and a unit instead of a key path."""

from __future__ import annotations

import re

from .scenario import field_at

__all__ = ["field_label", "labelled_axes"]

#: The fields sweeps vary most, as the paper and the docs write them.
SYMBOLS = {
    "cases.ratios": "payload/arm mass ratio",
    "controller.lam": "λ (rad/s)",
    "trajectory.duration": "trajectory duration T (s)",
    "payload.mass": "payload mass (kg)",
    "payload.inertia": "payload inertia (kg m²)",
    "integrator.rtol": "integrator rtol",
    "integrator.atol": "integrator atol",
    "integrator.max_step": "largest step (s)",
    "guard.min_sin_elbow": "guard: min |sin elbow angle|",
    "controller.period": "control period T (s)",
    "sensors.q_noise": "encoder noise σ_q (rad)",
    "sensors.qd_noise": "rate noise σ_qd (rad/s)",
    "actuators.torque_limit_fraction": "torque limit / peak along the reference",
    "controller.model_error": "controller's inertia model error (relative)",
}
_GAMMA = re.compile(r"^controller\.gamma\[(\d)\]$")
_POSE = re.compile(r"^trajectory\.(start|goal)\[(\d)\]$")


def field_label(key: str) -> str:
    """An axis label for the scenario field at ``key``: its symbol and unit
    (``controller.lam`` -> ``λ (rad/s)``, ``controller.gamma[0]`` -> ``Γ₁₁``), else
    the key path with the field's unit."""
    if key in SYMBOLS:
        return SYMBOLS[key]
    if m := _GAMMA.match(key):
        i = "₁₂₃₄"[int(m[1])] if int(m[1]) < 4 else m[1]
        return f"Γ{i}{i} (adaptation gain, 1:1 ratio)"
    if m := _POSE.match(key):
        j = int(m[2])
        coord = ("x", "y", "θ")[j] if j < 3 else m[2]
        return f"{m[1]} pose {coord} ({('m', 'm', 'rad')[j] if j < 3 else ''})"
    f = field_at(key)
    unit = f.unit if f is not None else ""
    if f is None and (m := re.search(r"\[(\d+)\]$", key)):  # an element of a list field
        f = field_at(key[:m.start()])
        units = f.unit.split(", ") if f is not None and f.unit else [""]
        unit = units[int(m[1])] if len(units) > 1 and int(m[1]) < len(units) else units[0]
    return f"{key} ({unit})" if unit else key


def labelled_axes(axes: list[dict]) -> list[dict]:
    """A sweep manifest's axes with a figure ``label`` each (`field_label`)."""
    return [{**a, "label": a.get("label") or field_label(a["key"])} for a in axes]
