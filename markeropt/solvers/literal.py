"""Solving the paper's literal model: the slot-linearised MILP with HiGHS, the continuous MINLP with SCIP.

Both go through Pyomo (``pyomo.contrib.solver``: ``highs``, ``scip_direct``). Each returns a
:class:`~markeropt.solvers.outcome.SolveOutcome` holding the layout as (face, offset) arrays and the
covered weight the model claims; :mod:`markeropt.placement.literal` re-evaluates it independently
(``status`` is "optimal" only when the solver proved it *and* the evaluation agrees with the model).
Both models test one point per marker: a scenario not under the paper's point model raises
:class:`~markeropt.errors.SolverError` when the model is built
(:func:`~markeropt.formulations.literal_data.require_point_model`).
"""
from __future__ import annotations

import time
from typing import Callable

import numpy as np

from markeropt.errors import SolverError
from markeropt.formulations.literal import build_literal, literal_data, model_size, sight_flags
from markeropt.model.geometry import TOL
from markeropt.solvers.outcome import SolveOutcome
from markeropt.solvers.highs import attach_progress, map_status
from markeropt.site.site import site_of

__all__ = ["run_literal", "run_literal_continuous", "literal_start"]


def _factory(name: str):
    from pyomo.contrib.solver.common.factory import SolverFactory

    opt = SolverFactory(name)
    if not opt.available():
        raise SolverError(f"the Pyomo solver {name!r} is not available (install highspy / pyscipopt)", key="formulation")
    return opt


def literal_start(sc, M: int, data=None) -> dict:
    """A complete feasible point of the slot model: greedy + swap slots, every flag at its best value.

    Returns {component name: {index: value}} for the variables of :func:`build_literal`.
    """
    from markeropt.candidates.candidates import slot_candidates
    from markeropt.formulations.cover import reduce_cover
    from markeropt.solvers.greedy import greedy_swap

    d = literal_data(sc) if data is None else data
    cand = slot_candidates(sc)
    model = reduce_cover(cand)
    chosen = sorted(int(model.columns[c]) for c in greedy_swap(model, M))
    if len(chosen) < M:  # too few useful slots: pad with the lowest free slots (separation is checked by HiGHS)
        used = set(chosen)
        chosen = sorted(chosen + [s for s in range(len(site_of(sc).slots)) if s not in used][: M - len(chosen)])
    fl = sight_flags(d)
    S, L, K = d.shape
    E = d.wall_end - d.wall_start
    val: dict = {name: {} for name in ("y", "G", "mu", "lam", "X", "gamma_A", "gamma_B", "a", "b", "c", "phi",
                                        "gamma_P", "gamma_W", "r", "s", "t", "u", "pi", "v", "q", "z")}
    z = np.zeros(K, dtype=bool)
    for i, s in enumerate(chosen):
        j = int(d.slot_wall[s])
        for s2 in range(S):
            val["y"][i, s2] = float(s2 == s)
        for j2 in range(L):
            val["G"][i, j2] = float(j2 == j)
            val["mu"][i, j2] = float(d.lam[s]) if j2 == j else 0.0
        val["lam"][i] = float(d.lam[s])
        for q in (0, 1):
            val["X"][i, q] = float(d.wall_start[j, q] + d.lam[s] * E[j, q])
        for k in range(K):
            val["gamma_A"][i, k] = float(d.gamma_a[s, k])
            val["gamma_B"][i, k] = float(d.gamma_b[s, k])
            for f in ("a", "b", "c", "v"):
                val[f][i, k] = float(fl[f][s, k])
            val["phi"][i, k] = float(fl["front"][s, k])
            val["q"][i, k] = float(fl["seen"][s, k])
            for j2 in range(L):
                val["gamma_P"][i, j2, k] = float(d.gamma_p[s, j2, k])
                val["gamma_W"][i, j2, k] = float(d.gamma_w[s, j2, k])
                rr, ss, tt, uu = (int(fl[f][s, j2, k]) for f in "rstu")
                val["r"][i, j2, k], val["s"][i, j2, k], val["t"][i, j2, k], val["u"][i, j2, k] = rr, ss, tt, uu
                val["pi"][i, j2, k] = float((rr + ss) * (tt + uu))
        z |= fl["seen"][s]
    for k in range(K):
        val["z"][k] = float(z[k])
    return val


def run_literal(sc, M: int, *, time_limit: float | None = None, threads: int | None = None,
                progress: Callable[[dict], None] | None = None, mip_rel_gap: float = 1e-6,
                highs_options: dict | None = None, start: bool = True, symmetry: bool = True,
                strength: str = "flags") -> SolveOutcome:
    """Solve the paper's eqs. 2–13, slot-linearised (:func:`~markeropt.formulations.literal.build_literal`), with HiGHS.

    maximise Σ_k w_k z_k  subject to eqs. 2–12 over the slots, one slot per marker.

    Parameters
    ----------
    time_limit : seconds for the whole call (the model build and the start included).
    threads : HiGHS worker threads.
    progress : called with {"incumbent", "bound", "gap", "nodes", "time"} (covered weight).
    mip_rel_gap : the relative gap at which HiGHS may call the incumbent optimal.
    highs_options : further HiGHS options by name. Presolve is off unless asked for: HiGHS 1.16's
        probing spends any time limit on these big-M rows (docs/formulation.md).
    start : hand HiGHS the greedy + swap layout with all flags set (:func:`literal_start`).
    symmetry : order the markers by slot index (exact).
    strength : valid inequalities added to the big-M rows, "bigm" | "flags" | "cover"
        (:func:`~markeropt.formulations.literal.build_literal`).

    Returns
    -------
    SolveOutcome
        The slots' (face, offset); ``objective`` the covered weight the model claims, ``bound`` HiGHS's
        dual bound (weight); ``info`` the formulation, the model's size and the chosen slots.
    """
    import highspy
    import pyomo.environ as pyo

    t0 = time.perf_counter()
    data = literal_data(sc)
    m = build_literal(sc, M, data, symmetry=symmetry, strength=strength)
    t_build = time.perf_counter() - t0
    opt = _factory("highs")
    opt.set_instance(m)
    h = opt._solver_model  # the highspy.Highs instance behind Pyomo's persistent interface: callbacks, start
    if start:
        for name, values in literal_start(sc, M, data).items():
            comp = getattr(m, name)
            for idx, x in values.items():
                if not comp[idx].fixed:
                    comp[idx].set_value(x, skip_validation=True)
        col = opt._pyomo_var_to_solver_var_map
        sol = np.zeros(h.getNumCol())
        for v in m.component_data_objects(pyo.Var):
            if id(v) in col and v.value is not None:
                sol[col[id(v)]] = v.value
        hs = highspy.HighsSolution()
        hs.col_value = sol.tolist()
        hs.value_valid = True
        h.setSolution(hs)
    if progress is not None:
        attach_progress(h, progress, t0)
    size = model_size(m) | {"nonzeros": int(h.getNumNz())}
    if threads is not None:
        # HiGHS keeps one thread pool per process: a pool sized by an earlier solve makes a different
        # `threads` value fail with "Not Set", so start a fresh pool
        highspy.Highs.resetGlobalScheduler(True)
    left = None if time_limit is None else max(1e-3, time_limit - (time.perf_counter() - t0))  # the limit covers the build too
    res = opt.solve(m, time_limit=left, threads=threads, rel_gap=mip_rel_gap, abs_gap=1e-9,
                    solver_options={"presolve": "off", **(highs_options or {})}, load_solutions=False,
                    raise_exception_on_nonoptimal_result=False)
    info = h.getInfo()
    status_name = h.modelStatusToString(h.getModelStatus())
    gap = float(info.mip_gap) if np.isfinite(info.mip_gap) else float("inf")
    status = map_status(status_name, gap, mip_rel_gap)
    if info.primal_solution_status != 2:
        return SolveOutcome(status=status if status != "optimal" else "error", message=f"HiGHS: {status_name}",
                            runtime_s=time.perf_counter() - t0,
                            info={"formulation": "literal", "strength": strength, "model": size})
    res.solution_loader.load_vars()
    slots = site_of(sc).slots
    chosen = [next(s for s in range(len(slots)) if m.y[i, s].value > 0.5) for i in range(M)]
    claimed = float(info.objective_function_value)
    return SolveOutcome(
        faces=np.array([int(slots.face[s]) for s in chosen], dtype=np.int64),
        offsets=np.array([float(slots.offset[s]) for s in chosen]),
        objective=claimed, bound=float(info.mip_dual_bound), gap=gap, status=status, nodes=int(info.mip_node_count),
        message=f"HiGHS: {status_name}", runtime_s=time.perf_counter() - t0,
        info={"formulation": "literal", "strength": strength, "model": size, "build_s": t_build,
              "model_covered_weight": claimed, "slots": chosen, "tolerance": mip_rel_gap},
    )


def _polish(sc, face: int, offset: float, poses: np.ndarray) -> float | None:
    """The offset on ``face`` nearest ``offset`` that every pose in ``poses`` sees exactly (the
    interval kernel), or None. Repairs a solver's answer that sits within its tolerance of an edge."""
    iv = site_of(sc).visibility.on_face(face)
    keep = np.isin(iv.pose, poses)
    cand = np.concatenate([[offset], iv.lo[keep], iv.hi[keep]])
    cand = cand[np.argsort(np.abs(cand - offset), kind="stable")]
    for o in cand:
        hit = (iv.lo <= o + TOL) & (iv.hi >= o - TOL)
        if set(map(int, poses)) <= set(map(int, iv.pose[hit])):
            return float(o)
    return None


def _int_or_none(v):
    try:
        return int(v)
    except (TypeError, ValueError):
        return None


_SCIP_STATUS = {"convergenceCriteriaSatisfied": "optimal", "maxTimeLimit": "time_limit", "interrupted": "interrupted",
                "iterationLimit": "node_limit", "provenInfeasible": "infeasible"}


def run_literal_continuous(sc, M: int, *, time_limit: float | None = None, gamma_bound: float | None = None,
                           scip_options: dict | None = None) -> SolveOutcome:
    """Solve the paper's MINLP with continuous λ (:func:`~markeropt.formulations.literal_continuous.build_continuous`)
    with SCIP, globally. For tiny instances only (M ≤ 2, a few walls, tens of poses).

    SCIP's layout is polished onto the exact interval kernel: each marker moves to the nearest offset
    from which every pose the model counts for it sees it exactly (SCIP works to a feasibility
    tolerance of 1e-6). ``objective`` is SCIP's incumbent and ``bound`` its dual bound (covered weight,
    None when not finite).
    """
    from markeropt.formulations.literal_continuous import build_continuous

    t0 = time.perf_counter()
    m = build_continuous(sc, M, gamma_bound=gamma_bound)
    opt = _factory("scip_direct")
    res = opt.solve(m, time_limit=time_limit, solver_options=dict(scip_options or {}), load_solutions=False,
                    raise_exception_on_nonoptimal_result=False)
    tc = res.termination_condition.name
    status = _SCIP_STATUS.get(tc, "error")
    bound = None if res.objective_bound is None or not np.isfinite(res.objective_bound) else float(res.objective_bound)
    if res.incumbent_objective is None:
        return SolveOutcome(bound=bound, status=status if status != "optimal" else "error", message=f"SCIP: {tc}",
                            runtime_s=time.perf_counter() - t0, info={"formulation": "literal_continuous"})
    res.solution_loader.load_vars()
    faces = site_of(sc).faces
    out_f, out_o, raw, polished = [], [], [], True
    for i in range(M):
        f = max(range(len(faces)), key=lambda f: m.G[i, f].value)
        o = float(m.lam[i].value) * float(faces.length[f])
        claims = np.array([k for k in range(len(site_of(sc).poses)) if m.z[k].value > 0.5 and
                           min(m.a[i, k].value, m.b[i, k].value, m.c[i, k].value, m.phi[i, k].value, m.v[i, k].value) > 0.5])
        o2 = _polish(sc, f, o, claims) if len(claims) else o
        polished &= o2 is not None
        raw.append((f, o))
        out_f.append(f)
        out_o.append(o if o2 is None else o2)
    claimed = float(res.incumbent_objective)
    return SolveOutcome(
        faces=np.array(out_f, dtype=np.int64), offsets=np.array(out_o, dtype=float), objective=claimed, bound=bound,
        status=status, nodes=_int_or_none(res.extra_info.get("NNodes")), message=f"SCIP: {tc}",
        runtime_s=time.perf_counter() - t0,
        info={"formulation": "literal_continuous", "model_covered_weight": claimed, "polished": bool(polished),
              "raw_offsets": raw, "gamma_bound": float(m.gamma_bound)},
    )
