"""The one place a :class:`~markeropt.placement.result.Placement` is made.

Every path (the covering MILP, the literal models, the objectives beyond eq. 13, the budget, the
continuous refinement, annealing, greedy) hands its layout here. The layout is re-evaluated with
:func:`~markeropt.coverage.evaluate.evaluate_coverage`, independently of the model that chose it, and
the value the model claims must agree with that evaluation: a disagreement is an internal error
(:class:`~markeropt.errors.SolverError`), or — for the models solved to a feasibility tolerance (the
literal big-M and MINLP models) — a status "error" and a message saying so.
"""
from __future__ import annotations

import numpy as np

from markeropt.candidates.candidates import Candidates
from markeropt.coverage.evaluate import evaluate_coverage
from markeropt.errors import SolverError
from markeropt.formulations.cover import CoverModel
from markeropt.placement.result import Placement
from markeropt.site.markers import marker_on_face
from markeropt.site.site import site_of

__all__ = ["assemble", "assemble_empty", "assemble_columns", "evaluate_layout", "layout_markers", "outcome_markers"]

#: Relative tolerance (of max(1, total weight)) within which the model and the evaluation must agree.
AGREEMENT_TOL = 1e-6
_FROM_INFO = object()


def evaluate_layout(sc, markers):
    """The independent evaluation of ``markers`` (coverage, weights, views of each pose)."""
    return evaluate_coverage(sc, markers, detail=True)


def assemble(sc, markers, *, M: int, status: str, method: str, runtime_s: float, claimed: float | None = None,
             agree: str = "equal", tol: float = AGREEMENT_TOL, mismatch: str | None = None, evaluation=None,
             value: float | None = None, norm: float | None = None, bound=None, gap=None, message: str = "",
             nodes: int | None = None, info: dict | None = None, objective: str = "coverage",
             guarantee=_FROM_INFO) -> Placement:
    """A Placement of ``markers``, re-evaluated independently.

    Parameters
    ----------
    claimed : the value (weight) the model claims for the layout; checked against the evaluation:
        ``agree="equal"`` within ``tol``·max(1, total weight), or ``agree="at_least"`` (the evaluation
        may find more, e.g. a polished layout). None: nothing to check.
    mismatch : None raises :class:`SolverError` on a disagreement; a message template (with
        ``{claimed}`` and ``{found}``) instead appends it to ``message`` and turns "optimal" into "error".
    evaluation : the evaluation of ``markers``, when the caller already made it (to derive its bound).
    value, norm : the objective's value and normaliser (objectives beyond eq. 13); by default the
        covered and total weight of the evaluation.
    guarantee : what ``bound`` proves (:attr:`Placement.guarantee`); by default ``info["guarantee"]``.
    """
    markers = tuple(markers)
    ev = evaluate_layout(sc, markers) if evaluation is None else evaluation
    if value is None:
        value, norm, coverage = ev.covered_weight, ev.total_weight, ev.coverage
    else:
        coverage = value / norm
    if claimed is not None:
        slack = tol * max(1.0, ev.total_weight)
        off = abs(value - claimed) > slack if agree == "equal" else value < claimed - slack
        if off and mismatch is None:
            raise SolverError(f"internal error: the model counts {claimed} covered weight, the evaluation {value}")
        if off:
            status = "error" if status == "optimal" else status
            message += mismatch.format(claimed=claimed, found=value)
    info = {} if info is None else info
    return Placement(
        markers=markers, coverage=coverage, covered_weight=value, total_weight=norm, bound=bound, gap=gap,
        status=status, method=method, runtime_s=runtime_s, scenario=sc.name, M=M, message=message, nodes=nodes,
        info=info, objective=objective, guarantee=info.get("guarantee") if guarantee is _FROM_INFO else guarantee,
    )


def assemble_empty(sc, M: int, *, status: str, method: str, runtime_s: float, message: str = "", bound=None,
                   info: dict | None = None, objective: str = "coverage", nodes: int | None = None,
                   guarantee=_FROM_INFO) -> Placement:
    """A Placement without a layout: none exists ("infeasible"), or a limit or a failure came first."""
    info = {} if info is None else info
    return Placement(
        markers=(), coverage=0.0, covered_weight=0.0, total_weight=float(site_of(sc).poses.weight.sum()),
        bound=bound, gap=None, status=status, method=method, runtime_s=runtime_s, scenario=sc.name, M=M,
        message=message, nodes=nodes, info=info, objective=objective,
        guarantee=info.get("guarantee") if guarantee is _FROM_INFO else guarantee,
    )


def assemble_columns(sc, cand: Candidates, model: CoverModel, cols, M, *, claimed: float | None = None,
                     **fields) -> Placement:
    """A Placement of the model columns ``cols`` (topped up to M, :func:`layout_markers`)."""
    return assemble(sc, layout_markers(sc, cand, model, cols, M), M=M, claimed=claimed, **fields)


def outcome_markers(sc, out) -> tuple:
    """The markers of an outcome that places them directly ((face, offset) arrays)."""
    return tuple(marker_on_face(sc, int(f), float(o)) for f, o in zip(out.faces, out.offsets))


def layout_markers(sc, cand: Candidates, model: CoverModel, cols, M) -> tuple:
    """The markers at the model columns ``cols``, topped up to M from the candidates the reduced model
    dropped (useless ones), away from conflicts."""
    cols = np.asarray(cols, dtype=np.int64)
    cand_idx = model.columns[cols] if len(model.columns) else cols
    markers = tuple(cand.marker(sc, int(c)) for c in cand_idx)
    if len(markers) < M:
        # the reduced model dropped useless columns: top up from all candidates, away from conflicts
        partners: dict[int, set] = {}
        for a, b in cand.conflicts:
            partners.setdefault(int(a), set()).add(int(b))
            partners.setdefault(int(b), set()).add(int(a))
        used = set(map(int, cand_idx))
        blocked = used.union(*(partners.get(c, set()) for c in used))
        extra = []
        for c in range(len(cand)):
            if len(markers) + len(extra) == M:
                break
            if c not in blocked:
                extra.append(c)
                blocked |= {c} | partners.get(c, set())
        markers += tuple(cand.marker(sc, c) for c in extra)
    return markers
