"""A part too large to prove whole, split by the poses seen from both sides: the split-pose bound.

Rooms joined by open doorways are one part (:mod:`markeropt.formulations.components`): a pose in a
doorway sees walls of both rooms. Split the part's columns into groups G_1..G_k and let a row count,
with its full weight, in every group whose columns it sees. A layout x is the union of its groups'
layouts x_i ⊆ G_i; a row it covers is covered by some x_i and counted there, so

    covered(x) ≤ Σ_i covered_i(x_i)    and    optimum(M) ≤ max_{Σ m_i ≤ M} Σ_i c_i(m_i),

with c_i the optimum of group i: the exact allocation over the groups' upper curves
(:func:`markeropt.solvers.decompose.allocate`) bounds the part, and any layout, evaluated on the
whole part, is the lower bound. The bound exceeds the optimum by at most the weight of the rows
counted twice (the poses seen from both sides of a cut), so the cuts are chosen where that weight
is small: spectral bisection of the blocks' affinity (the weight of the rows two blocks share), each
cut at the sweep point of least shared weight per column. The blocks are metre-long stretches of
wall (a stretch lies in one room; a long wall may run past several) joined with the columns a
conflict ties to them (the separation, on one face): the union of the groups' layouts keeps it.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from markeropt.formulations.components import Part, sub_model
from markeropt.formulations.cover import CoverModel

__all__ = ["SPLIT_COLS", "wall_blocks", "split_columns", "split_part", "split_parts", "double_counted"]

#: A part with more columns than this is split for its bound, into groups of at most half as many
#: (room-sized problems: the shipped rooms have ≤ 310 slots and certify whole; benchmarks/floor.py,
#: "doorways").
SPLIT_COLS = 600
#: Each cut leaves at least this share of the columns on either side.
BALANCE = 0.2
#: The columns of one stretch of wall this long (m) stay in one group (:func:`wall_blocks`).
BLOCK_M = 1.0
#: A part of more blocks than this is not split (the affinity of its blocks is dense).
MAX_BLOCKS = 4000


def _fiedler(S: np.ndarray) -> np.ndarray:
    """The Fiedler vector of the normalised Laplacian of the dense affinity ``S`` (zero diagonal),
    scaled back by D^-1/2 (the relaxed normalised cut, Shi & Malik 2000)."""
    d = S.sum(axis=1)
    inv = 1.0 / np.sqrt(np.maximum(d, 1e-300))
    L = np.eye(len(S)) - inv[:, None] * S * inv[None, :]
    _, vec = np.linalg.eigh(L)
    return vec[:, 1] * inv


def _bisect(A: sp.csc_matrix, w: np.ndarray, blocks: np.ndarray) -> np.ndarray:
    """A boolean side for each column of ``A`` (rows × columns): blocks kept whole, ordered along
    the Fiedler vector of their affinity (the weight of the rows two blocks share), cut at the
    sweep point with the least shared row weight per column on the smaller side."""
    n = A.shape[1]
    nb = int(blocks.max()) + 1
    P = sp.csr_matrix((np.ones(n), (np.arange(n), blocks)), shape=(n, nb))
    F = (A @ P).tocsr()
    F.data[:] = 1.0  # row r sees block b
    S = (F.T @ sp.diags(w) @ F).toarray()
    np.fill_diagonal(S, 0.0)
    order = np.argsort(_fiedler(S), kind="stable")
    pos = np.empty(nb, dtype=np.int64)
    pos[order] = np.arange(nb)
    Fc = F.tocoo()
    lo = np.full(A.shape[0], nb, dtype=np.int64)
    hi = np.full(A.shape[0], -1, dtype=np.int64)
    np.minimum.at(lo, Fc.row, pos[Fc.col])
    np.maximum.at(hi, Fc.row, pos[Fc.col])
    seen = hi >= 0
    # a row is cut at t (positions < t on one side) iff lo < t ≤ hi
    diff = np.zeros(nb + 1)
    np.add.at(diff, lo[seen] + 1, w[seen])
    np.add.at(diff, hi[seen] + 1, -w[seen])
    cut = np.cumsum(diff)[1:nb]  # t = 1..nb − 1
    left = np.cumsum(np.bincount(blocks, minlength=nb)[order])[:-1]
    small = np.minimum(left, n - left)
    ok = small >= max(1, BALANCE * n)
    score = np.where(ok, cut / np.maximum(small, 1), np.inf)
    if not np.isfinite(score).any():
        score = cut / np.maximum(small, 1)
    t = int(np.argmin(score)) + 1
    return pos[blocks] < t


def wall_blocks(face: np.ndarray, offset: np.ndarray, length_m: float = BLOCK_M) -> np.ndarray:
    """A block label for each column at (``face``, ``offset``): the stretches of ``length_m`` along
    each face (a long wall runs past several rooms; a stretch of it lies in one)."""
    key = np.stack([np.asarray(face, dtype=np.int64), np.floor(np.asarray(offset) / length_m).astype(np.int64)], axis=1)
    return np.unique(key, axis=0, return_inverse=True)[1].ravel()


def split_columns(model: CoverModel, max_cols: int, blocks: np.ndarray | None = None) -> list[np.ndarray]:
    """Groups of ``model``'s columns (ascending index arrays), each of at most ``max_cols`` columns
    unless one block is larger, cut by recursive spectral bisection (module docstring). A block is
    kept whole: the columns of one label of ``blocks`` (:func:`wall_blocks`), joined with those a
    conflict ties to them; without ``blocks``, the conflicts alone."""
    C = model.n_cols
    cf = model.conflicts.reshape(-1, 2)
    u, v = cf[:, 0], cf[:, 1]
    if blocks is not None:  # the columns of one label: one block (a chain through them)
        blocks = np.asarray(blocks)
        order = np.lexsort((np.arange(C), blocks))
        same = blocks[order[1:]] == blocks[order[:-1]]
        u, v = np.r_[u, order[:-1][same]], np.r_[v, order[1:][same]]
    G = sp.coo_matrix((np.ones(len(u)), (u, v)), shape=(C, C))
    _, block = connected_components(G, directed=False)
    A = model.matrix().tocsc()
    w = np.asarray(model.weight, dtype=float)
    todo, groups = [np.arange(C, dtype=np.int64)], []
    while todo:
        cols = todo.pop()
        _, b = np.unique(block[cols], return_inverse=True)
        if len(cols) <= max_cols or b.max() == 0 or b.max() + 1 > MAX_BLOCKS:
            groups.append(cols)
            continue
        side = _bisect(A[:, cols], w, b)
        todo += [cols[~side], cols[side]]
    return sorted(groups, key=lambda g: int(g[0]))


def split_part(part: Part, max_cols: int, blocks: np.ndarray | None = None) -> list[Part]:
    """``part`` as groups (:func:`split_columns`; ``blocks``: each of the part's columns' block),
    each a :class:`Part` whose rows are every row of ``part`` that sees one of its columns (rows seen
    from two groups are in both)."""
    groups = split_columns(part.model, max_cols, blocks)
    if len(groups) < 2:
        return [part]
    A = part.model.matrix().tocsc()
    out = []
    for g in groups:
        r = np.flatnonzero(np.diff(A[:, g].tocsr().indptr) > 0)
        weight = float(part.model.weight[r].sum())
        out.append(Part(part.rows[r], part.cols[g], weight, sub_model(part.model, r, g)))
    return out


def split_parts(parts: list[Part], split_cols: int = SPLIT_COLS, max_cols: int | None = None,
                blocks: np.ndarray | None = None) -> list[Part]:
    """``parts`` with each one of more than ``split_cols`` columns split into groups of at most
    ``max_cols`` (default ``split_cols // 2``; :func:`split_part`), heaviest first. ``blocks``: the
    block of each column of the model the parts are of (:func:`wall_blocks`)."""
    size = max(1, split_cols // 2) if max_cols is None else max_cols
    out = [q for p in parts for q in (split_part(p, size, None if blocks is None else np.asarray(blocks)[p.cols])
                                       if len(p.cols) > split_cols else [p])]
    return sorted(out, key=lambda p: (-p.weight, int(p.cols[0])))


def double_counted(parts: list[Part]) -> float:
    """The weight counted more than once by ``parts`` (0 for independent parts): what the split-pose
    bound may exceed the optimum by, at most."""
    if not parts:
        return 0.0
    rows = np.concatenate([p.rows for p in parts])
    w = np.concatenate([p.model.weight for p in parts])
    _, first = np.unique(rows, return_index=True)
    return float(w.sum() - w[first].sum())
