"""Loading cached kernels quickly: numba's cache loader without its two start-up costs.

numba's disk cache holds, for each compiled kernel, its machine code and the LLVM
bitcode of its whole module (every function it calls). To load a kernel, numba does
two things that a kernel which is only loaded, and never compiled against, does not
need:

* **It prepares its compiler.** Before a process's first load it imports and
  registers every typing and lowering implementation it has
  (``target_context.refresh()``: numpy's array functions, linear algebra, which
  imports ``scipy.linalg``, typed containers, random generators...): 0.3-0.45 s here.
  Loading needs only numba's runtime (``NRT_*``) and the symbols the machine code
  refers to; compiling something later refreshes the context there and then, as
  numba's compiler always does.
* **It parses the bitcode**, to list the symbols the kernel defines and so that a
  function compiled later can link the kernel's code into its own. The closed-loop
  integrator's and the signals' bitcode (1.5 and 1.3 MB) took 0.25-0.35 s to parse.

`install` gives numba a loader that, for dualarm's kernels, initialises only the
runtime before a load, reads the defined and the undefined symbols from the machine
code's ELF symbol table (the defined ones are the bitcode's: a test compares them),
and parses the bitcode only if another function links the kernel in
(`_get_module_for_linking`). If the machine code refers to a symbol that is not
registered yet, it refreshes the context first, as numba would have. The machine code
that runs, and so every result, is the same. Together the two took a one-process
``dualarm reproduce --no-figures --jobs 1`` from 1.11 to 0.72 s here (medians of 6).

It applies to numba 0.59 to 0.68, whose loader (``Cache.load_overload``,
``CPUCodeLibrary._unserialize``) it mirrors line for line, and to ELF objects
(Linux). Elsewhere, or with the environment variable ``DUALARM_LAZY_KERNEL_LOAD=0``,
numba loads kernels as it always does.
"""

from __future__ import annotations

import os
import struct

__all__ = ["install", "installed", "supported", "elf_symbols"]

#: The numba releases whose loader this mirrors (their code of it is the same).
NUMBA_VERSIONS = ((0, 59), (0, 68))

_SHT_SYMTAB = 2
_SHN_UNDEF = 0
_STT_KEPT = (0, 1, 2)  # STT_NOTYPE, STT_OBJECT, STT_FUNC (not sections or files)


def elf_symbols(obj: bytes) -> tuple[set[str], set[str]] | None:
    """The names an ELF64 little-endian object file defines (functions, data and
    untyped symbols with a section) and the names it refers to without defining them,
    or None if ``obj`` is not such a file."""
    if obj[:4] != b"\x7fELF" or obj[4] != 2 or obj[5] != 1:  # ELFCLASS64, ELFDATA2LSB
        return None
    (shoff,) = struct.unpack_from("<Q", obj, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", obj, 0x3A)
    defined: set[str] = set()
    undefined: set[str] = set()
    for i in range(shnum):
        sh = shoff + i * shentsize
        if struct.unpack_from("<I", obj, sh + 4)[0] != _SHT_SYMTAB:
            continue
        offset, size, link = struct.unpack_from("<QQI", obj, sh + 24)
        (strings,) = struct.unpack_from("<Q", obj, shoff + link * shentsize + 24)
        for name, info, _other, shndx, _value, _size in struct.iter_unpack(
                "<IBBHQQ", obj[offset:offset + size]):
            if name and info & 0xF in _STT_KEPT:
                start = strings + name
                (undefined if shndx == _SHN_UNDEF else defined).add(
                    obj[start:obj.index(b"\0", start)].decode())
    return defined, undefined


def installed() -> bool:
    """Whether numba loads kernels with `install`'s loader in this process."""
    from numba.core import codegen

    return getattr(codegen.CPUCodeLibrary, "_dualarm_lazy_load", False)


def supported() -> bool:
    """Whether this process's numba is one of `NUMBA_VERSIONS`, whose loader `install`
    mirrors."""
    import numba

    version = tuple(int(x) for x in numba.__version__.split(".")[:2] if x.isdigit())
    return NUMBA_VERSIONS[0] <= version <= NUMBA_VERSIONS[1]


def install() -> bool:
    """Give numba the loader of this module's docstring (once per process); returns
    whether it is installed (False: another numba, or ``DUALARM_LAZY_KERNEL_LOAD=0``)."""
    from llvmlite import binding as ll
    from numba.core import caching, codegen
    from numba.core.runtime import nrt

    if installed():
        return True
    if os.environ.get("DUALARM_LAZY_KERNEL_LOAD", "1") == "0" or not supported():
        return False
    library = codegen.CPUCodeLibrary
    eager_unserialize = library._unserialize.__func__
    linking_module = library._get_module_for_linking
    eager_load = caching.Cache.load_overload

    def load_overload(self, sig, target_context):
        # numba's, with only the runtime initialised instead of the whole context
        if not getattr(self._py_func, "__module__", "").startswith("dualarm."):
            return eager_load(self, sig, target_context)
        nrt.rtsys.initialize(target_context)
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)

    def _unserialize(cls, codegen_, state):
        # numba's ``kind == 'object'`` branch, with the symbols from the object code and
        # the shared bitcode kept unparsed
        name, kind, data = state
        symbols = elf_symbols(data[0]) if kind == "object" else None
        if symbols is None:
            return eager_unserialize(cls, codegen_, state)
        defined, undefined = symbols
        engine = codegen_._engine
        if any(not ll.address_of_symbol(s) and not engine.is_symbol_defined(s)
               for s in undefined):  # registered by the context's refresh: do it now
            from numba.core.registry import cpu_target

            cpu_target.target_context.refresh()
        object_code, shared_bitcode = data
        self = codegen_.create_library(name)
        assert isinstance(self, cls)
        self.enable_object_caching()
        self._set_compiled_object(object_code)
        self._dualarm_bitcode = shared_bitcode
        self._finalize_final_module()
        engine._defined_symbols |= defined
        return self

    def _get_module_for_linking(self):
        bitcode = self.__dict__.pop("_dualarm_bitcode", None)
        if bitcode is not None and self._shared_module is None:
            self._shared_module = ll.parse_bitcode(bitcode)
        return linking_module(self)

    library._dualarm_lazy_load = True
    library._get_module_for_linking = _get_module_for_linking
    library._unserialize = classmethod(_unserialize)
    caching.Cache.load_overload = load_overload
    return True
