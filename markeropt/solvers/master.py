"""The master LP of the branch-and-Benders-cut, in HiGHS: slot columns x, one θ per row group, the
budget, conflict and cut rows (:mod:`markeropt.solvers.benders`)."""
from __future__ import annotations

import numpy as np

from markeropt.formulations.cover import CoverModel
from markeropt.solvers.highs_model import new_highs

__all__ = ["Master"]


class Master:
    """The master LP in HiGHS: columns x_0..x_{C−1}, θ_0..θ_{G−1}; budget, conflicts and cuts as rows.

    Rows are split into G groups with a θ_g each (multi-cut Benders): a group's cut involves only
    the columns its rows see, and separating per group converges in far fewer rounds than one θ.
    """

    def __init__(self, model: CoverModel, M: int, group_weight: np.ndarray, side_rows=None, threads=None):
        import highspy

        self.hp = highspy
        self.C = C = model.n_cols
        self.G = G = len(group_weight)
        self.h = h = new_highs()
        h.setOptionValue("presolve", "off")  # every solve is a warm re-solve of a small LP
        if threads is not None:
            # one HiGHS thread pool per process: a pool sized by an earlier solve would refuse another
            # count, so start a fresh one (as solvers.highs.configure_highs does)
            highspy.Highs.resetGlobalScheduler(True)
            h.setOptionValue("threads", int(threads))
        inf = highspy.kHighsInf
        h.addCols(C + G, np.r_[np.zeros(C), np.ones(G)], np.zeros(C + G), np.r_[np.ones(C), group_weight],
                  0, np.array([], np.int32), np.array([], np.int32), np.array([]))
        h.changeObjectiveSense(highspy.ObjSense.kMaximize)
        h.addRow(-inf, float(M), C, np.arange(C, dtype=np.int32), np.ones(C))
        for g, hi in zip(*(side_rows or ((), ()))):  # the budget rows (markeropt.formulations.budget)
            h.addRow(-inf, float(hi), C, np.arange(C, dtype=np.int32), np.asarray(g, dtype=float))
        for a, b in model.conflicts:
            h.addRow(-inf, 1.0, 2, np.array([a, b], np.int32), np.ones(2))
        self.n_fixed_rows = h.getNumRow()
        self.lo = np.zeros(C)
        self.hi = np.ones(C)
        self.cuts = 0
        self.age = np.zeros(0, dtype=np.int64)

    def add_cuts(self, groups: np.ndarray, coef, const: np.ndarray) -> None:
        """Rows θ_g − Σ_c coef[g, c] x_c ≤ const[g] for the groups listed (coef: sparse G × C)."""
        import scipy.sparse as sp

        if len(groups) == 0:
            return
        self.add_cut_rows(groups, sp.csr_matrix(coef)[groups], np.asarray(const)[groups])

    def add_cut_rows(self, groups: np.ndarray, coef, const: np.ndarray) -> None:
        """Rows θ_{groups[i]} − Σ_c coef[i, c] x_c ≤ const[i], one per cut (cuts kept in a :class:`CutPool`)."""
        import scipy.sparse as sp

        n = len(groups)
        if n == 0:
            return
        B = sp.csr_matrix(coef)
        B.eliminate_zeros()
        starts = (B.indptr[:-1] + np.arange(n)).astype(np.int32)
        idx = np.empty(B.nnz + n, dtype=np.int32)
        val = np.empty(B.nnz + n)
        pos = np.arange(B.nnz) + np.repeat(np.arange(n), np.diff(B.indptr))
        idx[pos] = B.indices
        val[pos] = -B.data
        idx[starts + np.diff(B.indptr)] = self.C + np.asarray(groups, dtype=np.int64)
        val[starts + np.diff(B.indptr)] = 1.0
        self.h.addRows(n, np.full(n, -self.hp.kHighsInf), np.asarray(const, dtype=float), len(idx), starts, idx, val)
        self.cuts += n
        self.age = np.r_[self.age, np.zeros(n, dtype=np.int64)]

    def purge(self, max_age: int) -> None:
        """Drop cut rows slack for ``max_age`` solves (they can be separated again when needed)."""
        old = np.flatnonzero(self.age > max_age)
        if len(old) and len(old) < len(self.age):
            rows = (self.n_fixed_rows + old).astype(np.int32)
            self.h.deleteRows(len(rows), rows)
            self.age = self.age[self.age <= max_age]

    def reduced_costs(self) -> tuple[np.ndarray, np.ndarray]:
        """|reduced cost| of the x columns and which sit at their lower bound, at the last LP optimum."""
        d = np.abs(np.asarray(self.h.getSolution().col_dual)[: self.C])
        st = self.h.getBasis().col_status
        at_lower = np.array([s == self.hp.HighsBasisStatus.kLower for s in st[: self.C]])
        at_upper = np.array([s == self.hp.HighsBasisStatus.kUpper for s in st[: self.C]])
        return d, at_lower, at_upper

    def set_bounds(self, lo: np.ndarray, hi: np.ndarray) -> None:
        changed = np.flatnonzero((lo != self.lo) | (hi != self.hi)).astype(np.int32)
        if len(changed):
            self.h.changeColsBounds(len(changed), changed, lo[changed], hi[changed])
            self.lo, self.hi = lo.copy(), hi.copy()

    def solve(self):
        """(x̄, θ̄ per group) of the current LP, or None when infeasible."""
        self.h.run()
        if self.h.getModelStatus() != self.hp.HighsModelStatus.kOptimal:
            return None
        sol = self.h.getSolution()
        v = np.asarray(sol.col_value)
        if len(self.age):
            act = np.asarray(sol.row_value)[self.n_fixed_rows :]
            up = np.asarray(self.h.getLp().row_upper_)[self.n_fixed_rows :]
            self.age = np.where(up - act <= 1e-7 * max(1.0, float(v[self.C :].sum())), 0, self.age + 1)
        return v[: self.C], v[self.C :]
