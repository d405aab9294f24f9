"""The fast kernel loader (`dualarm.model.jit_load`): the symbols it reads from the
machine code are the ones numba's own loader reads from the bitcode, it loads without
preparing numba's compiler unless a symbol needs it, a kernel it loaded links into a
newly compiled function, and the switch that turns it off."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

from dualarm.model import jit_load

# A new process (a kernel loaded earlier in this one stays as it was loaded): it loads
# kernels from the cache through the installed loader, recording what each load got,
# then compiles a function that calls one of them.
_PROBE = textwrap.dedent("""
    import json, os, warnings
    import numpy as np
    from llvmlite import binding as ll
    from numba import njit
    from numba.core import base, codegen
    from dualarm.model import jit_load

    hidden = os.environ.get("PROBE_HIDE")  # a symbol to report as not registered yet
    if hidden:
        address_of_symbol = ll.address_of_symbol
        ll.address_of_symbol = lambda name: 0 if name == hidden else address_of_symbol(name)
    refreshes = []
    refresh = base.BaseContext.refresh

    def counted(self):
        refreshes.append(1)
        return refresh(self)

    base.BaseContext.refresh = counted

    jit_load.install()  # as importing the kernels does; the spy goes on top of it
    loads = []
    lazy_load = codegen.CPUCodeLibrary._unserialize.__func__

    def spy(cls, codegen_, state):
        lib = lazy_load(cls, codegen_, state)
        name, kind, data = state
        if kind == "object":
            mod = ll.parse_bitcode(data[1])  # what numba's own loader parses
            defined = {f.name for f in mod.functions if not f.is_declaration}
            defined |= {g.name for g in mod.global_variables if not g.is_declaration}
            loads.append({"name": name, "lazy": "_dualarm_bitcode" in lib.__dict__,
                          "same": jit_load.elf_symbols(data[0])[0] == defined,
                          "n": len(defined), "registered": defined
                          <= codegen_._engine._defined_symbols})
        return lib

    codegen.CPUCodeLibrary._unserialize = classmethod(spy)
    import dualarm as da
    from dualarm.model import kernels

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        arm = da.paper_system(1.0).arms[0]
    q = np.array([0.3, -0.7, 1.1])
    M = arm.mass_matrix(q)  # loads kernels.arm_mass_matrix (among others)
    lib = kernels.arm_mass_matrix.overloads[kernels.arm_mass_matrix.signatures[0]].library
    was_lazy = "_dualarm_bitcode" in lib.__dict__
    n_refreshed = len(refreshes)

    @njit
    def twice(L, m, c, Ic, base, q):  # links arm_mass_matrix's code into a new library
        return 2.0 * kernels.arm_mass_matrix(L, m, c, Ic, base, q)

    M2 = twice(*arm._arrays, q)
    print(json.dumps({"installed": jit_load.installed(), "loads": loads,
                      "was_lazy": was_lazy, "refreshed_to_load": n_refreshed,
                      "refreshed_to_compile": len(refreshes) - n_refreshed,
                      "parsed": lib._shared_module is not None,
                      "linked_ok": bool(np.array_equal(M2, 2.0 * M))}))
""")


def _probe(**env) -> dict:
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                         env={**os.environ, **env}, check=True, timeout=600)
    return json.loads(out.stdout.strip().splitlines()[-1])


LINUX = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="ELF objects: Linux")


@pytest.fixture(scope="module")
def probe() -> dict:
    got = _probe(DUALARM_LAZY_KERNEL_LOAD="1")
    if got["installed"] and not got["loads"]:  # nothing was cached yet: now it is
        got = _probe(DUALARM_LAZY_KERNEL_LOAD="1")
    return got


@pytest.fixture(scope="module")
def lazy(probe) -> dict:
    """`probe`'s report, or a skip where the loader does not apply."""
    if not probe["installed"]:
        pytest.skip("the lazy loader does not apply to this numba")
    return probe


@LINUX
def test_the_loader_is_installed_for_this_numba(probe):
    assert probe["installed"] == jit_load.supported()


@LINUX
def test_the_symbols_read_from_the_machine_code_are_the_bitcodes(lazy):
    assert lazy["loads"], "no kernel was loaded from numba's cache"
    for load in lazy["loads"]:
        assert load["lazy"], load["name"]
        assert load["n"] > 0 and load["same"], load["name"]
        assert load["registered"], load["name"]


@LINUX
def test_loading_does_not_prepare_the_compiler_unless_a_symbol_needs_it(lazy):
    assert lazy["refreshed_to_load"] == 0
    assert lazy["refreshed_to_compile"] > 0  # compiling `twice` refreshes, as ever
    hidden = _probe(DUALARM_LAZY_KERNEL_LOAD="1",
                    PROBE_HIDE="NRT_MemInfo_alloc_aligned")  # arm_mass_matrix allocates
    assert hidden["loads"] and hidden["refreshed_to_load"] > 0
    assert hidden["linked_ok"]


@LINUX
def test_a_lazily_loaded_kernel_links_into_a_new_function(lazy):
    assert lazy["was_lazy"]  # its bitcode was left unparsed at the load...
    assert lazy["parsed"]  # ...and parsed when `twice` linked it in
    assert lazy["linked_ok"]


def test_the_loader_can_be_turned_off():
    got = _probe(DUALARM_LAZY_KERNEL_LOAD="0")
    assert not got["installed"]
    assert not any(load["lazy"] for load in got["loads"])
    assert got["linked_ok"]


def test_elf_symbols_refuses_what_is_not_an_elf64_object():
    assert jit_load.elf_symbols(b"\xcf\xfa\xed\xfe" + bytes(60)) is None  # Mach-O
    assert jit_load.elf_symbols(b"\x7fELF\x01\x01" + bytes(58)) is None  # ELF32
