"""Software prefetch for compiled scatter loops (numba).

A z-buffer's writes land on pixels no hardware prefetcher can guess, so each new cache line stalls the
loop for a memory round trip. The kernels know the pixels some points ahead (a projected chunk) and ask
for those lines early: the misses then overlap instead of queueing one after another.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def prefetch_for_write(typingctx, array, index):
    """Ask for the cache line of ``array[index]`` (1-d, index in bounds) to be written soon: LLVM's
    ``llvm.prefetch`` (write, keep in all cache levels, data). A hint: no fault, no effect on values."""
    if not (isinstance(array, types.Array) and array.ndim == 1 and isinstance(index, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        array_type = signature.args[0]
        view = context.make_array(array_type)(context, builder, args[0])
        pointer = cgutils.get_item_pointer(context, builder, array_type, view, [args[1]], wraparound=False)
        byte_pointer = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        prefetch = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(ir.VoidType(), [byte_pointer, i32, i32, i32]), "llvm.prefetch.p0"
        )
        write, keep_everywhere, data = (ir.Constant(i32, value) for value in (1, 3, 1))
        builder.call(prefetch, [builder.bitcast(pointer, byte_pointer), write, keep_everywhere, data])
        return context.get_dummy_value()

    return types.void(array, index), codegen
