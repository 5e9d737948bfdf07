"""Borrowed arrays for the fused kernel: the same memory, without a reference count.

numba counts references to every array it passes to a kernel it does not inline: the callee
takes one on each array argument at its entry and releases it at its exit, and both are atomic
operations (about 20 cycles each, and a barrier to the CPU's reordering). The fused kernel
passes the same dozen arrays to the control step, forward kinematics, the world's contact, the
plant's period and their helpers every control period: about a hundred such operations, a
sixth of a period. :func:`borrowed` gives a view of an array with no reference count at all
(numba's null ``meminfo``, as for an array made by ``numba.carray`` on foreign memory), whose
counting is then a test of a null pointer. The memory is the caller's array, which stays alive
for the whole kernel call; a borrowed view must not outlive it (the fused kernel neither
returns nor stores one).
"""

from __future__ import annotations

from typing import Any

from .._jit import HAVE_NUMBA

__all__ = ["borrowed"]


def borrowed(array: Any) -> Any:  # the plain-Python path: the array itself
    """The array itself (plain Python; see the module docstring for the compiled one)."""
    return array


if HAVE_NUMBA:  # pragma: no branch - the fused path needs numba
    from numba.core import cgutils, types
    from numba.extending import intrinsic

    @intrinsic
    def borrowed(typingctx: Any, array: Any) -> Any:  # type: ignore[no-redef]
        """A view of ``array`` (same data, shape and strides) without a reference count."""
        if not isinstance(array, types.Array):
            return None

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            source = context.make_array(array)(context, builder, value=args[0])
            view = context.make_array(array)(context, builder)
            view.meminfo = cgutils.get_null_value(view.meminfo.type)
            view.parent = cgutils.get_null_value(view.parent.type)
            view.nitems = source.nitems
            view.itemsize = source.itemsize
            view.data = source.data
            view.shape = source.shape
            view.strides = source.strides
            return view._getvalue()

        return array(array), codegen
