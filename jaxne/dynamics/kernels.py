"""Where one evaluation of the field is cut into XLA kernels: :func:`once`.

XLA:CPU fuses a cheap value (products, sums, selects: the heading's polynomial sine, a rotated
vector, a regressor column) into *every* kernel that reads it and recomputes it there, once per
element that kernel writes (it has no multi-output fusion). A value read by many kernels, or
by a kernel that writes many elements, is then computed many times over. A gather is never
duplicated: :func:`once` passes a value through an identity gather, so that it is computed in
one kernel and read from memory by the rest. Each use is one more kernel (about 0.1-0.2 us on
this machine's class), so the field uses it only where a value feeds many elements: the
regressor and the control of (EL_controller), the Laplacian terms read by two blocks.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["once"]


def once(tree):
    """``tree`` unchanged in value, each array computed once (module docstring): an identity
    gather along its first axis (scalars pass as they are)."""
    def keep(a):
        if jnp.ndim(a) == 0:
            return a
        return a[jnp.arange(a.shape[0])]

    return jax.tree.map(keep, tree)
