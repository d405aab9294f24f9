"""``docs/scenario.md``, generated from the scenario schema (a test keeps it current)."""

from __future__ import annotations

from typing import Any

from .scenario import REQUIRED, SCHEMA, F, _fmt, _join, _range, paper_scenario

__all__ = ["schema_markdown"]


def schema_markdown() -> str:
    """``docs/scenario.md``: every field with its type, unit, default and meaning."""
    paper = paper_scenario()
    out = [
        "# Scenario fields",
        "",
        "Generated from `dualarm.study.scenario.SCHEMA` (a test keeps this page in step).",
        "Every key of a scenario file, with its unit, its default when omitted, and",
        "the value in the built-in `paper` scenario (`dualarm scenario show paper`).",
        "`notes` names the item of docs/paper-notes.md a field encodes. For arrays of tables",
        "(`arms`, link tables, grasps) the paper column shows the first entry.",
        "",
        "| key | type | unit | range | default | paper | notes | meaning |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def dflt(f: F) -> str:
        if f.default is REQUIRED:
            return "required"
        if f.default is None:
            return "(none)"
        if f.kind in ("table", "tables") and not f.default:
            return "-"
        return f"`{_fmt(f.default)}`"

    def paper_value(path: str) -> str:
        node: Any = paper
        for seg in path.replace("[]", "").split("."):
            if isinstance(node, list):
                node = node[0] if node else None
            if not isinstance(node, dict) or seg not in node:
                return ""
            node = node[seg]
        if isinstance(node, (dict, list)) and node and isinstance(
                node[0] if isinstance(node, list) else None, dict):
            return "(table)"
        if isinstance(node, str) and len(node) > 40:
            return "(text)"
        return f"`{_fmt(node)}`" if not isinstance(node, dict) else ""

    def walk(fields: dict, prefix: str):
        for key, f in fields.items():
            path = _join(prefix, key)
            kind = {"floats": "array", "matrix": "array of arrays", "tables": "array of tables",
                    "choice": " \\| ".join(str(c) for c in f.choices)}.get(f.kind, f.kind)
            if f.kind == "choices":
                kind = "array of " + " \\| ".join(f.choices)
            rng = _range(f).strip().removeprefix("in ").removesuffix(f" {f.unit}") \
                if (f.low is not None or f.high is not None) else ("> 0" if f.positive else "")
            out.append(f"| `{path}` | {kind} | {f.unit} | {rng} | {dflt(f)} | "
                       f"{paper_value(path)} | {f.note} | {f.doc} |")
            if f.fields:
                walk(f.fields, path + ("[]" if f.kind == "tables" else ""))

    walk(SCHEMA, "")
    return "\n".join(out) + "\n"
