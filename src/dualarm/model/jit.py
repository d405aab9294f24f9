"""The decorator of every compiled kernel in dualarm, and a clock compiled code can read."""

from __future__ import annotations

import time

from numba import njit, types
from numba.extending import intrinsic

from .jit_load import install

install()  # cached kernels load without numba's compiler set-up and bitcode parse (jit_load)

__all__ = ["kernel", "hot_kernel", "inline_kernel", "monotonic", "c_view"]

#: Every kernel: cached to disk; IEEE arithmetic (x / 0 gives inf or nan instead
#: of raising; the kernels test determinants and pivots themselves), which also
#: shortens compilation; the GIL released while it runs (so that another thread,
#: e.g. the one that handles Ctrl-C, can ask a long integration to stop). The
#: runtime (allocation and reference counting of arrays) is on, and set explicitly,
#: so that a kernel called from a `hot_kernel` keeps it.
kernel = njit(cache=True, error_model="numpy", nogil=True, _nrt=True)

#: A kernel of the right-hand side's hot path: as `kernel`, but compiled without
#: numba's runtime. It allocates nothing (it works in the caller's workspace), and
#: so needs no reference counting: every array view passed to a function otherwise
#: costs an atomic increment and decrement, which made up more than half of an
#: evaluation's time. It may call a `kernel` that returns no array (that one frees
#: what it allocates); it cannot allocate or return an array itself.
hot_kernel = njit(cache=True, error_model="numpy", nogil=True, _nrt=False)
#: A `hot_kernel` that numba inlines into its callers (``inline="always"``, at the
#: level of numba's IR): for the hot path's functions that take workspaces. A
#: compiled call passes every array of a tuple argument one by one (a `PlantWork`
#: is 35 arrays, about 60 ns a call); inlined, the arrays are not passed at all.
#: Inlined into a `hot_kernel` it runs without numba's runtime; into a `kernel`
#: (the allocating forms), with it.
inline_kernel = njit(cache=True, error_model="numpy", nogil=True, _nrt=False, inline="always")

#: The clock `monotonic` reads: the one of Python's ``time.monotonic`` (POSIX).
_CLOCK = getattr(time, "CLOCK_MONOTONIC", None)


@intrinsic
def _clock_gettime(typingctx):
    """Seconds on the POSIX clock ``_CLOCK`` (libc ``clock_gettime``, called by its
    symbol name, so that the kernels that use it stay cacheable)."""
    from llvmlite import ir
    from numba.core import cgutils

    def codegen(context, builder, signature, args):
        i64 = ir.IntType(64)
        f64 = ir.DoubleType()
        timespec = ir.LiteralStructType([i64, i64])  # (tv_sec, tv_nsec) on LP64 systems
        ts = cgutils.alloca_once(builder, timespec)
        fnty = ir.FunctionType(ir.IntType(32), [ir.IntType(32), timespec.as_pointer()])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "clock_gettime")
        builder.call(fn, [ir.Constant(ir.IntType(32), _CLOCK), ts])
        sec = builder.load(cgutils.gep_inbounds(builder, ts, 0, 0))
        nsec = builder.load(cgutils.gep_inbounds(builder, ts, 0, 1))
        return builder.fadd(builder.sitofp(sec, f64),
                            builder.fmul(builder.sitofp(nsec, f64), ir.Constant(f64, 1e-9)))

    return types.float64(), codegen


@intrinsic
def c_view(typingctx, ary, shape):
    """A C-contiguous 1-D array ``ary`` viewed with ``shape`` (a tuple of integers whose
    product is ``ary``'s size; the caller checks it): ``ary.reshape(shape)`` without
    reshape's size check and its call into numba's C helper, which cost about 10 ns
    a view, and a workspace takes about 40 of them."""
    if not (isinstance(ary, types.Array) and ary.ndim == 1 and ary.layout == "C"
            and isinstance(shape, types.UniTuple) and isinstance(shape.dtype, types.Integer)):
        return None
    from numba.core import cgutils
    from numba.core.imputils import impl_ret_borrowed
    from numba.np.arrayobj import make_array, populate_array

    retty = ary.copy(ndim=shape.count, layout="C")

    def codegen(context, builder, signature, args):
        src = make_array(signature.args[0])(context, builder, args[0])
        out = make_array(retty)(context, builder)
        dims = [context.cast(builder, d, shape.dtype, types.intp)
                for d in cgutils.unpack_tuple(builder, args[1])]
        strides = [src.itemsize]
        for d in reversed(dims[1:]):
            strides.insert(0, builder.mul(strides[0], d))
        populate_array(out, data=src.data, shape=dims,
                       strides=strides, itemsize=src.itemsize, meminfo=src.meminfo,
                       parent=src.parent)
        return impl_ret_borrowed(context, builder, retty, out._getvalue())

    return retty(ary, shape), codegen


if _CLOCK is not None:
    @kernel
    def monotonic():
        """``time.monotonic()`` in compiled code (s): a wall-clock deadline check
        costs about 25 ns."""
        return _clock_gettime()
else:  # pragma: no cover - no POSIX clock (Windows): no wall-clock limit in compiled code
    @kernel
    def monotonic():
        """No clock here: always 0.0 (only the evaluation budget bounds a run)."""
        return 0.0
