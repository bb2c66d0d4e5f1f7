"""Sparse assembly of the step NLP's constraint Jacobian from per-point blocks.

CasADi's AD through mapped calls is several times slower than placing the per-point
Jacobians' nonzeros where they go (docs/benchmarks.md, *Tuning*); these two helpers do the
placing.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["placement", "stacked"]


def placement(blocks: ca.Sparsity, width: int, select: ca.DM) -> tuple[ca.Sparsity, np.ndarray] | None:
    """Sparsity and nonzeros of ``diagcat(blocks split every width columns) @ select`` when
    ``select`` picks one distinct entry of ``w`` per row (so that every nonzero of the product
    is one nonzero of the blocks): ``(sparsity, indices into the blocks' nonzeros)``; None
    for any other ``select``."""
    sel = select.sparsity()
    rows_sel, cols_sel = sel.get_triplet()
    values = np.asarray(select.nonzeros())
    if (len(rows_sel) != select.shape[0] or len(set(rows_sel)) != len(rows_sel) or len(set(cols_sel)) != len(cols_sel)
            or not np.all(values == 1.0)):
        return None
    tagged = ca.DM(blocks, np.arange(1.0, blocks.nnz() + 1.0))
    product = ca.diagcat(*ca.horzsplit(tagged, width)) @ select
    return product.sparsity(), np.asarray(product.nonzeros(), dtype=np.int64) - 1


def stacked(blocks: list[ca.MX]) -> ca.MX:
    """``vertcat(blocks)`` as one placement of the blocks' nonzeros (CasADi evaluates a
    vertical concatenation of wide sparse matrices through transposes)."""
    sparsity = ca.vertcat(*[b.sparsity() for b in blocks])
    offset = np.cumsum([0] + [b.nnz() for b in blocks])
    tagged = ca.vertcat(*[ca.DM(b.sparsity(), offset[i] + np.arange(1.0, b.nnz() + 1.0)) for i, b in enumerate(blocks)])
    perm = np.asarray(tagged.nonzeros(), dtype=np.int64) - 1
    nonzeros = ca.vertcat(*[b.nz[:] for b in blocks if b.nnz() > 0])
    return ca.sparsity_cast(nonzeros[perm.tolist()], sparsity)
