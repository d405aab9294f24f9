"""Fuzzing the inputs a user types: scenario files, --set overrides and sweep files.

Whatever the input, the answer is a result or one `DualarmError` line; never another
exception (a traceback), never a hang. The case checks run; nothing is simulated.
"""

from __future__ import annotations

import sys

import pytest

import dualarm as da
from dualarm.study import build, sweepfile
from dualarm.study.scenario import SCHEMA, apply_set, paper_scenario, parse_scenario, to_toml

hypothesis = pytest.importorskip("hypothesis")
st = hypothesis.strategies


def _paths(fields: dict, prefix: str = "") -> list[str]:
    out = []
    for key, f in fields.items():
        path = f"{prefix}.{key}" if prefix else key
        if f.kind == "tables":
            out.append(path)
            out += _paths(f.fields or {}, f"{path}[0]")
        elif f.kind == "table":
            out += _paths(f.fields or {}, path)
        else:
            out.append(path)
            if f.kind in ("floats", "matrix", "choices"):
                out.append(f"{path}[0]")
    return out


PATHS = _paths(SCHEMA)
SCALARS = st.one_of(
    st.integers(min_value=-(10**400), max_value=10**400), st.integers(-10, 10),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(
        [0.0, -0.0, 5e-324, 1e-300, 1e300, 1e308, 0.5, 1.0, 2.0, 1e9, -1.0]),
    st.booleans(), st.text(max_size=12), st.sampled_from(["com", "distal", "RK4", "adaptive"]))
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=8)


def _answers(fn) -> None:
    """``fn()`` either returns or raises a DualarmError."""
    try:
        fn()
    except da.DualarmError:
        pass


def _check(scn) -> None:
    build.check_scenario(scn)


@hypothesis.settings(max_examples=250, deadline=None, derandomize=True, database=None,
                     suppress_health_check=list(hypothesis.HealthCheck))
@hypothesis.given(edits=st.lists(st.tuples(st.sampled_from(PATHS), VALUES), min_size=1,
                                 max_size=3))
def test_set_overrides_never_crash(edits):
    def run():
        scn = paper_scenario()
        for key, value in edits:
            scn = apply_set(scn, f"{key}={_toml_value(value)}")
        _check(scn)

    _answers(run)


@hypothesis.settings(max_examples=150, deadline=None, derandomize=True, database=None,
                     suppress_health_check=list(hypothesis.HealthCheck))
@hypothesis.given(text=st.one_of(
    st.text(max_size=200),
    st.builds(lambda base, cut, junk: base[:cut] + junk + base[cut:],
              st.just(to_toml(paper_scenario(), comments=False)),
              st.integers(0, 2000), st.text(max_size=30)),
    st.builds(lambda depth: "a = " + "[" * depth + "]" * depth, st.integers(1, 5000))))
@hypothesis.example(text="[payload]\nmass = " + "9" * 400)
def test_scenario_files_never_crash(text):
    _answers(lambda: _check(parse_scenario(text)))


AXIS = st.fixed_dictionaries({"key": st.one_of(st.sampled_from(PATHS), st.text(max_size=10))},
                             optional={"values": VALUES, "scale": VALUES,
                                       "range": st.fixed_dictionaries({}, optional={
                                           "start": SCALARS, "stop": SCALARS, "num": SCALARS,
                                           "scale": SCALARS}),
                                       "random": st.fixed_dictionaries({}, optional={
                                           "distribution": st.sampled_from(
                                               ["uniform", "loguniform", "normal", "x"]),
                                           "low": SCALARS, "high": SCALARS, "mean": SCALARS,
                                           "std": SCALARS, "num": SCALARS, "seed": SCALARS})})


@hypothesis.settings(max_examples=120, deadline=None, derandomize=True, database=None,
                     suppress_health_check=list(hypothesis.HealthCheck))
@hypothesis.given(axes=st.lists(AXIS, max_size=2), combine=st.sampled_from(["grid", "zip", 3]))
@hypothesis.example(axes=[{"key": "scenario.name", "range": {"start": 10**400, "stop": 0,
                                                             "num": 0}}], combine="grid")
@hypothesis.example(axes=[{"key": "controller.lam", "values": [10**5000]}], combine="grid")
def test_sweep_files_never_crash(axes, combine):
    lines = ["[sweep]", 'base = "paper"', f"combine = {_toml_value(combine)}"]
    for a in axes:
        lines.append("[[axis]]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in a.items()]
    text = "\n".join(lines) + "\n"

    def run():
        sweep = sweepfile.parse_sweep(text, "fuzz", max_cases=50)
        from dualarm.study.sweep import expand_sweep

        expand_sweep(sweep)

    _answers(run)


def _toml_value(v) -> str:
    """A TOML value for ``v`` (an inline table for a dict, a string for anything odd)."""
    from dualarm.study.scenario import toml_string

    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        limit = sys.get_int_max_str_digits()
        sys.set_int_max_str_digits(0)  # write even a huge integer (the reader has the limit)
        try:
            return str(v)
        finally:
            sys.set_int_max_str_digits(limit)
    if isinstance(v, float):
        return {"inf": "inf", "-inf": "-inf", "nan": "nan"}.get(repr(v), repr(v))
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_string(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    return toml_string(str(v))


@pytest.mark.parametrize("assignment, key", [
    ("payload.mass=" + "1" * 401, "payload.mass"),  # 10**400: overflows a float
    ("payload.mass=" + "1" * 5000, "payload.mass"),  # too long for Python to read
    ("cases.ratios=[1e-300]", "cases.ratios[0]"),
    ("trajectory.duration=1e308", "trajectory.duration"),
    ("integrator.atol=5e-324", "integrator.atol"),
    ("cases.t_final=1e9", "cases.t_final"),
    ("controller.lam=1e300", "controller.lam"),
    ("integrator.max_step=1e-12", "integrator.max_step"),
    ("cases.ratios=[1, 1]", "cases.ratios"),
    ("cases.ratios=[1, 1.0000001]", "cases.ratios"),
    ('arms[1].name="a"', "arms"),
    ('arms[0].name="A,B"', "arms[0].name"),
    ("payload.com=" + "[" * 3000 + "]" * 3000, "payload.com"),
])
def test_absurd_values_get_one_line_naming_the_key(assignment, key, tmp_path, capsys):
    from dualarm import cli

    code = cli.main(["reproduce", "--out", str(tmp_path / "o"), "--set", assignment, "--quiet"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and f"{key}" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_a_run_that_would_not_fit_in_memory_is_refused():
    scn = paper_scenario()
    with pytest.raises(da.DualarmError, match="would record 5e\\+07 samples"):
        apply_set(apply_set(scn, "output.rate=1e5"), "cases.t_final=500")


def test_an_rk4_step_longer_than_the_output_interval_is_refused():
    scn = apply_set(paper_scenario(), "integrator.method=RK4")
    with pytest.raises(da.DualarmError, match="integrator.dt: 0.02 s is longer than the output"):
        apply_set(scn, "integrator.dt=0.02")
