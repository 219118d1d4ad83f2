"""The cut pool: Benders cuts of one covering model kept across solves with different M.

Used by :func:`markeropt.solvers.benders.branch_and_cut` and the coverage curve
(:mod:`markeropt.placement.curve`), which solves one model for M = 1, 2, … in turn.
"""
from __future__ import annotations

import numpy as np

from markeropt.formulations.cover import CoverModel

__all__ = ["CutPool"]


class CutPool:
    """Benders cuts kept across solves of one covering model with different M (a coverage curve).

    A cut θ_g ≤ const + Σ_c coef_c x_c bounds the covered weight of the rows of group g whatever M is
    (it only uses w_r z_r ≤ w_r·min(1, A_r x)), so the cuts one M separated are valid for every other
    M of the same model and groups. The pool remembers the model it belongs to by a fingerprint of its
    rows, weights and grouping; handed a different model it starts empty. At most ``max_rows`` cuts are
    kept (the latest); the master purges the ones a solve does not need.
    """

    def __init__(self, max_rows: int = 20_000):
        self.max_rows = int(max_rows)
        self.key = None
        self.groups: list[np.ndarray] = []
        self.coef: list = []
        self.const: list[np.ndarray] = []
        self.reused = 0  # cuts handed to later solves, in total

    @staticmethod
    def fingerprint(model: CoverModel, n_groups: int) -> str:
        import hashlib

        A = model.matrix().tocsr()
        h = hashlib.sha1()
        for a in (np.asarray(model.weight, dtype=float), A.indptr, A.indices, np.asarray(model.conflicts).ravel()):
            h.update(np.ascontiguousarray(a).tobytes())
        return f"{model.n_rows}x{model.n_cols}/{n_groups}/{h.hexdigest()}"

    def attach(self, model: CoverModel, n_groups: int) -> None:
        """Use the pool for ``model``: kept if it is the model the cuts came from, else emptied."""
        key = self.fingerprint(model, n_groups)
        if key != self.key:
            self.key, self.groups, self.coef, self.const = key, [], [], []

    def record(self, groups: np.ndarray, coef, const: np.ndarray) -> None:
        if len(groups) == 0:
            return
        self.groups.append(np.asarray(groups, dtype=np.int64))
        self.coef.append(coef[groups])
        self.const.append(np.asarray(const)[groups])
        while sum(len(g) for g in self.groups) > self.max_rows and len(self.groups) > 1:
            self.groups.pop(0), self.coef.pop(0), self.const.pop(0)

    def __len__(self) -> int:
        return sum(len(g) for g in self.groups)

    def rows(self):
        """(groups, coef rows, const) of every kept cut, one block, or None when empty."""
        import scipy.sparse as sp

        if not self.groups:
            return None
        return np.concatenate(self.groups), sp.vstack(self.coef).tocsr(), np.concatenate(self.const)
