"""Branch-and-Benders-cut for the covering model with SCIP's tree: the cuts of :mod:`.benders` in a
SCIP constraint handler (pyscipopt).

The master is that of :mod:`.benders`: the C slot binaries x, one θ_g per row group g (the same
groups, :func:`markeropt.solvers.benders._row_groups`), Σ x ≤ M and the conflict rows, maximise Σ θ_g.
The pose rows are enforced by one constraint handler:

- ``conssepalp`` adds, at a fractional LP point x̄, the group cuts θ_g ≤ Σ_{r∈g} w_r min(1, A_r x) that
  x̄ violates (the cut of :meth:`markeropt.solvers.benders._Search.cuts_at`, tight at x̄);
- ``consenfolp`` does the same at an LP point integral in x; a violated cut is added and the node
  re-solved (``SEPARATED``), a cut infeasible for the local bounds cuts the node off (``CUTOFF``);
- ``consenfops`` (pseudo solutions) asks for the LP; ``conscheck`` rejects any solution whose θ_g
  exceeds what its x covers in group g;
- ``conslock``: a cut can be violated by lowering an x or raising a θ, so x is down-locked and θ
  up-locked (SCIP's dual reductions stay valid).

Presolve is off, so SCIP keeps every variable and the handler sees the model as built. The start is
the project's multi-start swap layout. SCIP's own separators and primal heuristics are off and its
reliability branching trusts one strong-branching sample (``scip_defaults=False``, the default): on
this master the LP carries thousands of dense Benders rows, so each general-purpose cut round, dive
or strong-branching LP is expensive, and they closed little (docs/placement.md, "SCIP's settings":
room 1 M = 8 certified in 43 s where the first settings were 1.25 % open after 60 s; M = 10 open at
1.31 % instead of 2.53 % after 60 s). When every row weight is an integer, every layout covers an
integer weight and SCIP stops at an absolute gap of 0.999 less the margin (:func:`_absgap`): the bound then rounds down to the
incumbent, a proof (docs/placement.md, "Objective integrality"); with fractional weights the relative
gap ``mip_rel_gap`` is used instead.

Integer window counts n_w = Σ_{s∈w} x_s over windows of ``window`` consecutive columns of one wall
segment (an exact reformulation: each n_w is a sum of binaries) are branched on before x
(``chgVarBranchPriority``): a branch n_w ≤ k / n_w ≥ k + 1 moves markers between parts of a wall
rather than one slot at a time. Wall segments are the maximal chains of columns c, c + 1 of one face
that some row sees together (:func:`wall_windows`).

Statuses: "optimal" only when SCIP stops proven (status optimal, or the gap limit under the
integrality argument above); "time_limit" / "node_limit" with SCIP's dual bound otherwise;
"interrupted" on Ctrl-C or SIGTERM (their Python handler asks SCIP to stop: ``userinterrupt``). ``bound`` is SCIP's dual bound (never below the
incumbent), a valid upper bound: every cut is valid for every layout.
"""
from __future__ import annotations

import signal
import threading
import time
from contextlib import contextmanager
from typing import Callable

import numpy as np
import scipy.sparse as sp

from markeropt.errors import SolverError
from markeropt.formulations.cover import CoverModel
from markeropt.solvers.benders import _row_groups, _Search, integral_weights, integrality_margin
from markeropt.solvers.outcome import SolveOutcome

try:  # pyscipopt is a dependency (pyproject.toml); without it only solver="scip" refuses to run
    from pyscipopt import SCIP_PARAMSETTING, SCIP_RESULT, Conshdlr, Model, quicksum
except ImportError:  # pragma: no cover - the solver refuses to run, the module still imports
    Model = None
    Conshdlr = object

__all__ = ["scip_branch_and_cut", "wall_windows", "SCIP_STATUS", "N_GROUPS"]

#: θ's (row groups) of solver="scip" when none are asked for: fewer, denser cuts keep its LPs small
#: (exploratory runs, docs/placement.md "SCIP's settings": 32 slightly ahead of 64, 128 and 256; the
#: committed before/after of all the settings: ``python -m benchmarks.milp --scip-settings``)
N_GROUPS = 32

#: SCIP's status → markeropt's status, when the stop is not a proof of optimality
SCIP_STATUS = {"timelimit": "time_limit", "userinterrupt": "interrupted", "nodelimit": "node_limit",
               "totalnodelimit": "node_limit", "stallnodelimit": "node_limit", "infeasible": "infeasible",
               # SCIP's gap limit met on its own numbers, but not our proof's: a limit, not a certificate
               # (SCIP's limits are set inside the proof's tolerances so that this should not happen)
               "gaplimit": "node_limit"}


class _Cuts:
    """The group cuts of the branch-and-cut in :mod:`.benders` (its ``cuts_at``, not a copy)."""

    cuts_at = _Search.cuts_at

    def __init__(self, model: CoverModel, n_groups: int):
        self.A = model.matrix().tocsr()
        self.w = model.weight
        group = _row_groups(model, max(1, min(n_groups, model.n_rows)))
        self.G = int(group.max()) + 1 if len(group) else 1
        self.S = sp.csr_matrix((np.ones(len(group)), (group, np.arange(len(group)))), shape=(self.G, len(group)))
        self.group_weight = np.asarray(self.S @ self.w).ravel()

    def group_value(self, x) -> np.ndarray:
        """Σ_{r∈g} w_r min(1, A_r x) per group: the most θ_g can be at x (the covered weight, x integral)."""
        return np.asarray(self.S @ (self.w * np.minimum(1.0, self.A @ x))).ravel()


def wall_windows(model: CoverModel, window: int = 8, faces=None) -> list[np.ndarray]:
    """Windows of ``window`` consecutive columns within each wall segment, the last window of a
    segment possibly shorter; windows of one column are left out (their count is x itself).

    A segment is a maximal chain of columns c, c + 1 on one face (``faces``: the face of each column)
    that some row sees together; without ``faces``, chains of columns seen together (a run may go
    round a corner, so such a window may too)."""
    C = model.n_cols
    if C == 0 or window < 2:
        return []
    linked = np.zeros(max(C - 1, 0), dtype=bool)  # c and c + 1 lie in one run of some row
    span = model.run_stop - model.run_first >= 2
    for a, b in zip(model.run_first[span], model.run_stop[span]):
        linked[a : b - 1] = True
    if faces is not None:
        faces = np.asarray(faces)
        linked &= faces[1:] == faces[:-1]
    cuts = np.flatnonzero(~linked) + 1
    out = []
    for seg in np.split(np.arange(C), cuts):
        for i in range(0, len(seg), window):
            w = seg[i : i + window]
            if len(w) >= 2:
                out.append(w)
    return out


def _nested_windows(model: CoverModel, window, faces) -> tuple[list[np.ndarray], list[int]]:
    """The windows of every size in ``window`` (an int or sizes; None: none), each kept once, with
    the branching priority of its size: larger windows first (10 + rank from the smallest)."""
    sizes = sorted({int(window)} if isinstance(window, (int, np.integer)) else {int(v) for v in (window or ())})
    seen, out, prio = set(), [], []
    for rank, size in enumerate(sizes):
        for w in wall_windows(model, size, faces):
            key = tuple(w.tolist())
            if key not in seen:
                seen.add(key)
                out.append(w)
                prio.append(10 + rank)
    return out, prio


def _absgap(W: float) -> float:
    """SCIP's absolute gap limit with integral weights. A stop within it must be a proof for
    :func:`_outcome` — ⌊dual + margin⌋ ≤ best — so gap + margin stays 1e-3 below one weight unit
    (room for SCIP's own tolerances on θ); 0.999 alone is not (room 1 at 13.181 m, M = 10: SCIP
    stopped 0.995 above the incumbent, within 0.999 yet not within the proof's margin)."""
    return max(0.0, 0.999 - integrality_margin(W))


def _settings(m, scip_defaults: bool) -> None:
    """SCIP's separators and heuristics off, reliability branching on one sample — unless ``scip_defaults``
    (the module docstring says why). The Benders cuts are our constraint handler's, not a separator's,
    so they are separated either way."""
    if scip_defaults:
        return
    for name in m.getParams():
        if name.startswith("separating/") and name.endswith("/freq") and name.count("/") == 2:
            m.setParam(name, -1)  # every separator plugin (gomory, cmir, clique, …)
    m.setHeuristics(SCIP_PARAMSETTING.OFF)
    m.setParam("branching/relpscost/maxreliable", 1.0)
    m.setParam("branching/relpscost/minreliable", 1.0)


def _build(model, M, cuts, *, time_limit, threads, mip_rel_gap, integral, node_limit, window, faces, progress, t0, W,
           verbose, scip_defaults=False, side_rows=None):
    """SCIP's model: x and θ, Σx ≤ M, the conflicts, the side rows G x ≤ h, the window counts
    branched on first, SCIP's limits, and the constraint handler that separates the Benders cuts."""
    C, G = model.n_cols, cuts.G
    m = Model("markeropt-cover")
    if not verbose:
        m.hideOutput()
    m.setPresolve(SCIP_PARAMSETTING.OFF)  # SCIP keeps every variable: the handler sees the model as built
    _settings(m, scip_defaults)
    m.setParam("timing/clocktype", 2)  # wall clock
    # Ctrl-C goes to Python's handler (_signals_stop), not SCIP's: the caller (the CLI) must learn
    # of it too, or a sweep would go on to its next M
    m.setParam("misc/catchctrlc", False)
    if time_limit is not None:
        m.setParam("limits/time", max(0.01, float(time_limit)))
    if node_limit is not None:
        m.setParam("limits/nodes", int(node_limit))
    if threads is not None:
        m.setParam("lp/threads", int(threads))
    if integral and _absgap(W) > 0:
        m.setParam("limits/absgap", _absgap(W))
        m.setParam("limits/gap", 0.0)
    else:  # fractional weights, or so much total weight that the margin eats the weight unit
        # half the tolerance: SCIP measures its gap to its own primal value (θ within its tolerances),
        # _outcome to the layout's evaluated coverage
        m.setParam("limits/gap", 0.5 * float(mip_rel_gap))

    x = [m.addVar(f"x{c}", vtype="B", obj=0.0) for c in range(C)]
    theta = [m.addVar(f"t{g}", vtype="C", lb=0.0, ub=float(cuts.group_weight[g]), obj=1.0) for g in range(G)]
    m.setMaximize()
    m.addCons(quicksum(x) <= M, name="budget")
    for a, b in np.asarray(model.conflicts, dtype=np.int64).reshape(-1, 2):
        m.addCons(x[int(a)] + x[int(b)] <= 1, name=f"sep{a}_{b}")
    if side_rows is not None:  # e.g. a budget Σ cost·x ≤ B and its integer-hull facets (formulations/budget.py)
        G_rows, h = side_rows
        for i, (g, hi) in enumerate(zip(np.atleast_2d(G_rows), np.atleast_1d(h))):
            nz = np.flatnonzero(g)
            m.addCons(quicksum(float(g[c]) * x[int(c)] for c in nz) <= float(hi), name=f"side{i}")
    windows, priority = _nested_windows(model, window, faces)
    counts = []
    for i, (win, pr) in enumerate(zip(windows, priority)):
        counts.append(n := m.addVar(f"n{i}", vtype="I", lb=0.0, ub=float(min(len(win), M)), obj=0.0))
        m.addCons(n == quicksum(x[int(c)] for c in win), name=f"win{i}")
        m.chgVarBranchPriority(n, pr)

    hdlr = _BendersHandler(cuts, x, theta, progress, t0, W)
    m.includeConshdlr(hdlr, "markeropt_cover", "group Benders cuts of the covering rows", sepapriority=100000,
                      enfopriority=-100, chckpriority=-100, sepafreq=1, propfreq=-1, eagerfreq=-1,
                      maxprerounds=0, delaysepa=False, needscons=True)
    m.addPyCons(m.createCons(hdlr, "cover", initial=True, separate=True, enforce=True, check=True,
                             propagate=False, local=False, modifiable=False, dynamic=False, removable=False))

    return m, x, theta, windows, counts, hdlr


def _add_start(m, model, cuts, x, theta, windows, counts, start) -> None:
    """``start`` (columns of a feasible layout) as SCIP's first solution, θ at the layout's group values."""
    C = model.n_cols
    start = np.sort(np.asarray(start, dtype=np.int64))
    xs = np.zeros(C)
    xs[start] = 1.0
    sol = m.createSol()
    for c in range(C):
        m.setSolVal(sol, x[c], float(xs[c]))
    for g, v in enumerate(cuts.group_value(xs)):
        m.setSolVal(sol, theta[g], float(v))
    for i, win in enumerate(windows):
        m.setSolVal(sol, counts[i], float(xs[win].sum()))
    m.addSol(sol)



def _outcome(m, model, M, x, hdlr, windows, start, *, integral, mip_rel_gap, W, G, t0, side_rows=None) -> SolveOutcome:
    """The best layout SCIP or the start holds, with SCIP's dual bound and a status it has proven."""
    start = np.sort(np.asarray(start, dtype=np.int64))
    scip_status = m.getStatus()
    best_cols, best = start, model.covered_weight(start)
    if m.getNSols() > 0:
        xb = np.array([m.getSolVal(m.getBestSol(), v) for v in x])
        cols = np.flatnonzero(xb > 0.5)
        v = model.covered_weight(cols)
        if len(cols) <= M and v > best and _meets_side_rows(cols, side_rows):
            best_cols, best = cols, v
    dual = float(m.getDualbound())
    if not np.isfinite(dual):
        dual = W
    dual = min(dual, W)
    margin = integrality_margin(W)
    int_proof = integral and np.floor(dual + margin) <= np.round(best)
    rel_proof = dual <= best + max(1e-9 * max(1.0, W), mip_rel_gap * best)
    if hdlr.interrupted or scip_status == "userinterrupt":
        status = "interrupted"
    elif scip_status in ("optimal", "gaplimit") and (int_proof or rel_proof or scip_status == "optimal"):
        status = "optimal"
    else:
        status = SCIP_STATUS.get(scip_status, "error")
    bound = max(best, dual)
    if status == "optimal" and int_proof:
        bound = best  # every layout covers an integer ≤ ⌊dual⌋ = best
    # the root LP's bound (the least value it reached as cuts came in); never below the final bound,
    # which only falls from there (W when no root LP was solved)
    root = min(W, hdlr.root) if hdlr.root is not None else W
    root = max(root, bound)
    nodes = int(m.getNNodes())
    return SolveOutcome(
        columns=np.sort(best_cols), objective=float(best), bound=float(bound), status=status, nodes=nodes,
        message=f"SCIP {m.version()} branch-and-Benders-cut: {scip_status}, {nodes} nodes, {hdlr.n_cuts} cuts, "
                f"{len(windows)} window counts",
        info={"cuts": hdlr.n_cuts, "lp_solves": int(m.getNLPs()), "lp_iterations": int(m.getNLPIterations()),
              "root_bound": min(root, W), "scip_status": scip_status, "windows": len(windows),
              "groups": G, "integral": bool(integral)},
        gap=max(0.0, (bound - best) / max(best, 1e-12)),
        runtime_s=time.perf_counter() - t0,
    )


def _meets_side_rows(cols, side_rows) -> bool:
    """Whether the layout ``cols`` keeps G x ≤ h (with SCIP's feasibility tolerance)."""
    if side_rows is None:
        return True
    G_rows, h = side_rows
    return bool(np.all(np.atleast_2d(G_rows)[:, cols].sum(axis=1) <= np.atleast_1d(h) + 1e-6))


def scip_branch_and_cut(
    model: CoverModel,
    M: int,
    *,
    start: np.ndarray,
    time_limit: float | None = None,
    threads: int | None = None,
    mip_rel_gap: float = 1e-6,
    progress: Callable[[dict], None] | None = None,
    n_groups: int | None = None,
    window: int | tuple[int, ...] | None = 8,
    integral: bool | None = None,
    node_limit: int | None = None,
    faces=None,
    verbose: bool = False,
    scip_defaults: bool = False,
    side_rows: tuple[np.ndarray, np.ndarray] | None = None,
) -> SolveOutcome:
    """Maximise covered weight over layouts of at most M columns with SCIP's branch-and-cut.

    Parameters
    ----------
    start : columns of a feasible layout, handed to SCIP as its first solution.
    time_limit : seconds (wall clock); None for no limit.
    threads : SCIP's ``lp/threads`` (the LP solver's threads; SCIP's tree search is sequential).
    mip_rel_gap : SCIP's relative gap limit, when the weights are not all integers.
    progress : called with {"incumbent", "bound", "gap", "nodes", "time"} (covered weight), at most
        every 0.5 s, from the constraint handler.
    n_groups : number of θ's (row groups); None: :data:`N_GROUPS`.
    window : length of the window-count variables branched on before x, or several lengths (nested
        windows, the longer branched on first); None or < 2: none.
    integral : stop at an absolute gap of 0.999 less the margin (every layout's value is an integer); None: when every
        row weight is integral within 1e-9, False: the relative gap only.
    node_limit : SCIP's node limit; None for none.
    faces : (C,) face of each column: windows stay on one face (see :func:`wall_windows`).
    scip_defaults : keep SCIP's own separators, heuristics and branching reliability (the settings of
        the first version of this engine, for benchmarks.milp --scip-settings).
    side_rows : (G, h), extra rows G x ≤ h over the columns (a budget and its hull facets); ``start``
        must keep them.
    """
    if Model is None:
        raise SolverError("solver='scip' needs pyscipopt (pip install pyscipopt), or pass solver='branch-and-cut'",
                          key="solver")
    t0 = time.perf_counter()
    cuts = _Cuts(model, N_GROUPS if n_groups is None else n_groups)
    if integral is None:
        integral = integral_weights(model.weight)
    W = float(model.weight.sum())

    m, x, theta, windows, counts, hdlr = _build(model, M, cuts, time_limit=time_limit, threads=threads,
                                                mip_rel_gap=mip_rel_gap, integral=integral, node_limit=node_limit,
                                                window=window, faces=faces, progress=progress, t0=t0, W=W, verbose=verbose,
                                                scip_defaults=scip_defaults, side_rows=side_rows)
    _add_start(m, model, cuts, x, theta, windows, counts, start)
    try:
        with _signals_stop(hdlr):
            m.optimize()
    except KeyboardInterrupt:  # raised outside the solve's callbacks (a handler installed meanwhile)
        hdlr.interrupted = True
    return _outcome(m, model, M, x, hdlr, windows, start, integral=integral, mip_rel_gap=mip_rel_gap, W=W, G=cuts.G, t0=t0,
                    side_rows=side_rows)



@contextmanager
def _signals_stop(hdlr: "_BendersHandler"):
    """While SCIP solves, a SIGINT or SIGTERM whose Python handler would raise (the CLI's, Python's
    default Ctrl-C) asks SCIP to stop instead: an exception raised inside a SCIP callback becomes a
    SCIP error, not an interrupt. After the solve the signal goes to the handler it was meant for
    (a ``KeyboardInterrupt`` it raises is the stop already made), so the CLI still records it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    came, old = [], {}

    def stop(signum, frame):
        came.append(signum)
        hdlr.interrupted = True
        hdlr.model.interruptSolve()

    for s in (signal.SIGINT, signal.SIGTERM):
        prev = signal.getsignal(s)
        if callable(prev):  # SIG_IGN / SIG_DFL stay as they are
            old[s] = prev
            signal.signal(s, stop)
    try:
        yield
    finally:
        for s, prev in old.items():
            signal.signal(s, prev)
        if came:
            try:
                old[came[0]](came[0], None)
            except KeyboardInterrupt:
                pass


class _BendersHandler(Conshdlr):
    """The covering rows of the master, as group Benders cuts: separate, enforce, check, lock."""

    def __init__(self, cuts: _Cuts, x, theta, progress, t0, W):
        super().__init__()
        self.cuts, self.x, self.theta = cuts, x, theta
        self.progress, self.t0, self.last = progress, t0, 0.0
        # violation that counts: SCIP's feasibility tolerance is 1e-6 relative; ask a little more
        self.tol = 1e-6 * np.maximum(1.0, cuts.group_weight)
        self.n_cuts = 0
        self.interrupted = False
        self.W = W
        self.root = None  # the smallest root LP value seen (the root bound)

    def _point(self, sol=None):
        m = self.model
        xv = np.array([m.getSolVal(sol, v) for v in self.x])
        tv = np.array([m.getSolVal(sol, v) for v in self.theta])
        return np.clip(xv, 0.0, 1.0), tv

    def _separate(self, force: bool):
        """Add the violated group cuts at the current LP point: (number added, infeasible?)."""
        xv, tv = self._point()
        coef, const = self.cuts.cuts_at(xv)
        viol = np.flatnonzero(tv > const + coef @ xv + self.tol)
        m, infeasible = self.model, False
        for g in viol:
            row = m.createEmptyRowUnspec(name=f"bc{self.n_cuts}", lhs=None, rhs=float(const[g]), local=False,
                                         removable=True)
            m.cacheRowExtensions(row)
            m.addVarToRow(row, self.theta[g], 1.0)
            lo, hi = coef.indptr[g], coef.indptr[g + 1]
            for c, a in zip(coef.indices[lo:hi], coef.data[lo:hi]):
                if a != 0.0:
                    m.addVarToRow(row, self.x[int(c)], -float(a))
            m.flushRowExtensions(row)
            infeasible |= bool(m.addCut(row, forcecut=force))
            m.releaseRow(row)
            self.n_cuts += 1
        return len(viol), infeasible

    def _report(self):
        m = self.model
        if m.getDepth() == 0 and not m.inProbing() and m.getLPSolstat() == 1:  # LP optimal; the root LP only falls as cuts come in
            # SCIP's LP value is in its transformed space, a minimisation of minus the objective with its
            # own offset: back to the maximised coverage (objective scale 1)
            v = float(m.getObjoffset(original=True)) - (float(m.getLPObjVal()) + float(m.getObjoffset(original=False)))
            self.root = v if self.root is None else min(self.root, v)
        if self.progress is None:
            return
        now = time.perf_counter()
        if now - self.last < 0.5:
            return
        self.last = now
        inc, ub = float(m.getPrimalbound()), float(min(m.getDualbound(), self.W))
        self.progress({"incumbent": inc, "bound": ub, "gap": (ub - inc) / max(abs(inc), 1e-12),
                       "nodes": int(m.getNNodes()), "time": now - self.t0})

    def _interrupt(self):
        self.interrupted = True
        self.model.interruptSolve()

    def conssepalp(self, constraints, nusefulconss):
        try:
            self._report()
            n, infeasible = self._separate(force=True)
        except KeyboardInterrupt:
            self._interrupt()
            return {"result": SCIP_RESULT.DIDNOTRUN}
        if infeasible:
            return {"result": SCIP_RESULT.CUTOFF}
        return {"result": SCIP_RESULT.SEPARATED if n else SCIP_RESULT.DIDNOTFIND}

    def consenfolp(self, constraints, nusefulconss, solinfeasible):
        try:
            self._report()
            n, infeasible = self._separate(force=True)
        except KeyboardInterrupt:
            self._interrupt()
            return {"result": SCIP_RESULT.INFEASIBLE}
        if infeasible:
            return {"result": SCIP_RESULT.CUTOFF}
        return {"result": SCIP_RESULT.SEPARATED if n else SCIP_RESULT.FEASIBLE}

    def consenfops(self, constraints, nusefulconss, solinfeasible, objinfeasible):
        xv, tv = self._point()
        if np.any(tv > self.cuts.group_value(xv) + self.tol):
            return {"result": SCIP_RESULT.SOLVELP}
        return {"result": SCIP_RESULT.FEASIBLE}

    def conscheck(self, constraints, solution, checkintegrality, checklprows, printreason, completely):
        xv, tv = self._point(solution)
        ok = not np.any(tv > self.cuts.group_value(xv) + self.tol)
        return {"result": SCIP_RESULT.FEASIBLE if ok else SCIP_RESULT.INFEASIBLE}

    def conslock(self, constraint, locktype, nlockspos, nlocksneg):
        m = self.model
        for v in self.x:  # lowering x can violate θ_g ≤ Σ w min(1, A x): down-lock
            m.addVarLocksType(v, locktype, nlockspos, nlocksneg)
        for v in self.theta:  # raising θ can: up-lock
            m.addVarLocksType(v, locktype, nlocksneg, nlockspos)
