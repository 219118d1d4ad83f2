"""The paper's MINLP (eqs. 2–13), modelled literally and linearised over the slots for HiGHS.

Every marker i chooses one slot, ``y[i, s] ∈ {0, 1}``, Σ_s y[i, s] = 1. Then the paper's G_ij
(eq. 2), λ_i and X_i (eq. 3) and the weights γA, γB (eq. 6), γP, γW (eq. 8) are *linear* in the
slot binaries, because each is a fixed number at each slot. Those numbers are computed once, in
numpy (:func:`~markeropt.formulations.literal_data.literal_data`), with the kernel's conventions of
:func:`markeropt.site.visibility.sees`; the Pyomo model (:func:`build_literal`) only indexes them,
one builder per family of constraints (positions, field of view, line of sight, coverage, the
scenario's rules, the valid inequalities).

Every product of a flag and a continuous quantity (eqs. 7 and 9) becomes a big-M row whose M is the
largest violation any slot can produce for that very row (pose k, wall j) — the tightest constant
valid for that row. The binary products of eq. 11 ((r+s)(t+u)) and eq. 12 (a·b·c·v, with the front
flag φ the paper leaves implicit) are linearised exactly. docs/formulation.md gives the reading of
each equation, the big-M values and the proof that the optimum equals the compact model's.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from markeropt.errors import SolverError
from markeropt.formulations.literal_data import (GAMMA_P_CLIP, LiteralData, big_m, literal_data, require_point_model,
                                                 sight_flags)
from markeropt.model.geometry import TOL
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["LiteralData", "literal_data", "sight_flags", "big_m", "build_literal", "model_size", "STRENGTHS",
           "require_point_model"]


#: Valid inequalities added to the big-M model (all exact on integer points; see docs/formulation.md).
STRENGTHS = ("bigm", "flags", "cover")


def build_literal(sc: "Scenario", M: int, data: LiteralData | None = None, *, symmetry: bool = True,
                  strength: str = "flags"):
    """The slot-linearised MINLP of the paper as a Pyomo ``ConcreteModel`` (a MILP).

    Component names follow the paper: ``G`` (eq. 2), ``lam``, ``X`` (eq. 3), ``gamma_A``, ``gamma_B``
    (eq. 6), ``a, b, c`` (eq. 7), ``phi`` (front face, docs/reference/visibility.md rule 1), ``gamma_P``, ``gamma_W``
    (eq. 8), ``r, s, t, u`` (eq. 9), ``v`` (eq. 11), ``z`` (eq. 12), ``coverage`` (eq. 13). The slot
    choice is ``y``; every component's ``doc`` names its equation. ``symmetry`` orders the markers by
    slot index (exact: markers are interchangeable).

    ``strength`` adds valid inequalities, implied by the big-M rows at every integer point:
    ``"bigm"`` none (the paper's rows only); ``"flags"`` (default) one indicator row per flag,
    flag ≤ Σ_{s where its condition holds} y_is — the convex hull of each flag's big-M row; ``"cover"``
    also q_ik ≤ Σ_{s seen from k} y_is (the compact model's covering row, per marker).

    A marker is a point here: ``sc`` must be under the paper's point model, else
    :class:`~markeropt.errors.SolverError` (:func:`require_point_model`, docs/marker_model.md).
    """
    require_point_model(sc)
    if strength not in STRENGTHS:
        raise SolverError(f"`strength` must be one of {', '.join(map(repr, STRENGTHS))}, not {strength!r}", key="strength")
    import pyomo.environ as pyo

    d = literal_data(sc) if data is None else data
    S, L, K = d.shape
    BM = big_m(d)
    slot_of_wall = [np.flatnonzero(d.slot_wall == j) for j in range(L)]
    m = pyo.ConcreteModel(name="paper eqs. 2-13, slot-linearised")
    m.I = pyo.RangeSet(0, M - 1, doc="markers i")
    m.J = pyo.RangeSet(0, L - 1, doc="walls j (docs/reference/scenario.md numbering)")
    m.K = pyo.RangeSet(0, K - 1, doc="poses k")
    m.S = pyo.RangeSet(0, S - 1, doc="slots s")
    m.D = pyo.Set(initialize=[0, 1], doc="coordinates 1, 2 of the paper")

    _positions(m, d, slot_of_wall)
    _field_of_view(m, d, BM)
    _line_of_sight(m, d, BM)
    _coverage(m, d, M)
    _scenario_rules(m, sc, S, M, symmetry)
    if strength != "bigm":
        _add_indicator_rows(m, d, M, cover=strength == "cover")
    for i in range(M):
        for j in range(L):
            if len(slot_of_wall[j]) == 0:
                m.G[i, j].fix(0)  # a wall that takes no marker (unmountable, too short)
    return m


def _positions(m, d: LiteralData, slot_of_wall) -> None:
    """Marker positions, eqs. 2–3: the slot choice y, G, λ (through μ = λ·G) and X."""
    import pyomo.environ as pyo

    # --- marker positions: eqs. 2–3 -------------------------------------------------------------
    m.y = pyo.Var(m.I, m.S, domain=pyo.Binary, doc="slot form of eqs. 2-3: marker i at slot s")
    m.G = pyo.Var(m.I, m.J, domain=pyo.Binary, doc="eq. 2: G_ij = 1 if marker i is on wall j")
    m.mu = pyo.Var(m.I, m.J, bounds=(0, 1), doc="eq. 3: the product lambda_i * G_ij (linearised)")
    m.lam = pyo.Var(m.I, bounds=(0, 1), doc="eq. 3: lambda_i, position of marker i along its wall")
    lo, hi = d.slot_xy.min(axis=0), d.slot_xy.max(axis=0)
    m.X = pyo.Var(m.I, m.D, bounds=lambda m, i, k: (lo[k], hi[k]), doc="eq. 3: X_i, position of marker i")

    m.one_slot = pyo.Constraint(m.I, rule=lambda m, i: sum(m.y[i, s] for s in m.S) == 1,
                                doc="eqs. 2-3, slot form: each marker takes exactly one slot")
    m.G_def = pyo.Constraint(m.I, m.J, rule=lambda m, i, j: m.G[i, j] == sum(m.y[i, int(s)] for s in slot_of_wall[j]),
                             doc="eq. 2: G_ij = sum of the slots of wall j")
    m.eq2 = pyo.Constraint(m.I, rule=lambda m, i: sum(m.G[i, j] for j in m.J) == 1, doc="eq. 2: sum_j G_ij = 1")
    m.mu_def = pyo.Constraint(
        m.I, m.J, rule=lambda m, i, j: m.mu[i, j] == sum(float(d.lam[s]) * m.y[i, int(s)] for s in slot_of_wall[j]),
        doc="eq. 3: lambda_i G_ij = sum_s lambda_s y_is over the slots of wall j (exact: one y is 1)")
    m.lam_def = pyo.Constraint(m.I, rule=lambda m, i: m.lam[i] == sum(m.mu[i, j] for j in m.J),
                               doc="eq. 3: lambda_i = sum_j lambda_i G_ij (sum_j G_ij = 1)")
    E = d.wall_end - d.wall_start
    m.eq3 = pyo.Constraint(
        m.I, m.D, rule=lambda m, i, k: m.X[i, k] == sum(float(d.wall_start[j, k]) * m.G[i, j] + float(E[j, k]) * m.mu[i, j] for j in m.J),
        doc="eq. 3: X_i = sum_j G_ij I_j + lambda_i sum_j G_ij (T_j - I_j)")


def _field_of_view(m, d: LiteralData, BM: dict) -> None:
    """Field of view, eqs. 4–7: γA, γB (eq. 6), the flags a, b, c (eq. 7) and the front face φ."""
    import pyomo.environ as pyo

    # --- field of view: eqs. 4–7 ------------------------------------------------------------------
    ga_lo, ga_hi = d.gamma_a.min(axis=0), d.gamma_a.max(axis=0)
    gb_lo, gb_hi = d.gamma_b.min(axis=0), d.gamma_b.max(axis=0)
    m.gamma_A = pyo.Var(m.I, m.K, bounds=lambda m, i, k: (ga_lo[k], ga_hi[k]), doc="eq. 6: weight of PA")
    m.gamma_B = pyo.Var(m.I, m.K, bounds=lambda m, i, k: (gb_lo[k], gb_hi[k]), doc="eq. 6: weight of PB")
    AP, BP = d.A - d.P, d.B - d.P
    m.eq6 = pyo.Constraint(
        m.I, m.K, m.D,
        rule=lambda m, i, k, q: m.X[i, q] == float(d.P[k, q]) + float(AP[k, q]) * m.gamma_A[i, k] + float(BP[k, q]) * m.gamma_B[i, k],
        doc="eq. 6: X_i = P_k + gamma_A (A_k - P_k) + gamma_B (B_k - P_k)")
    m.a = pyo.Var(m.I, m.K, domain=pyo.Binary, doc="eq. 7: a_ik = 1 only if gamma_A >= 0")
    m.b = pyo.Var(m.I, m.K, domain=pyo.Binary, doc="eq. 7: b_ik = 1 only if gamma_B >= 0")
    m.c = pyo.Var(m.I, m.K, domain=pyo.Binary, doc="eq. 7: c_ik = 1 only if gamma_A + gamma_B <= 1 (the range)")
    m.eq7_a = pyo.Constraint(m.I, m.K, rule=lambda m, i, k: m.gamma_A[i, k] >= -float(BM["a"][k]) * (1 - m.a[i, k]),
                             doc="eq. 7: a gamma_A >= 0 as big-M, M = -min_s gamma_A")
    m.eq7_b = pyo.Constraint(m.I, m.K, rule=lambda m, i, k: m.gamma_B[i, k] >= -float(BM["b"][k]) * (1 - m.b[i, k]),
                             doc="eq. 7: b gamma_B >= 0 as big-M, M = -min_s gamma_B")

    def eq7_c(m, i, k):
        if d.range_kind == "triangle":
            return m.gamma_A[i, k] + m.gamma_B[i, k] - 1 <= float(BM["c"][k]) * (1 - m.c[i, k])
        if d.range_kind == "disc":  # the disc |X - P| <= R replaces the triangle's far edge (docs/reference/visibility.md)
            return m.c[i, k] <= sum(m.y[i, int(s)] for s in np.flatnonzero(d.in_range[:, k]))
        return m.c[i, k] == 1  # infinite range: the paper's third case, no range condition

    m.eq7_c = pyo.Constraint(m.I, m.K, rule=eq7_c, doc="eq. 7: c (gamma_A + gamma_B - 1) <= 0 as big-M, M = max_s gamma_A + gamma_B - 1")
    m.phi = pyo.Var(m.I, m.K, domain=pyo.Binary, doc="docs/reference/visibility.md rule 1 (implicit in the paper): marker i faces pose k")
    m.front = pyo.Constraint(m.I, m.K, rule=lambda m, i, k: m.phi[i, k] <= sum(m.y[i, int(s)] for s in np.flatnonzero(d.front[:, k])),
                             doc="front face: phi_ik <= sum of the slots whose face pose k is in front of")


def _line_of_sight(m, d: LiteralData, BM: dict) -> None:
    """Line of sight, eqs. 8–11: γP, γW (eq. 8), the flags r, s, t, u (eq. 9), π and v (eq. 11)."""
    import pyomo.environ as pyo

    Wl, eps, L = d.wall_length, d.eps, d.shape[1]
    # --- line of sight: eqs. 8–11 -----------------------------------------------------------------
    m.IJK = pyo.Set(initialize=m.I * m.J * m.K, dimen=3)
    m.gamma_P = pyo.Var(m.IJK, bounds=GAMMA_P_CLIP, doc="eq. 8: gamma_P, along the sight line P_k -> X_i")
    m.gamma_W = pyo.Var(m.IJK, bounds=lambda m, i, j, k: (-1 - eps / Wl[j], 2 + eps / Wl[j]), doc="eq. 8: gamma_W, along wall j")
    gp = d.gamma_p.transpose(1, 2, 0).tolist()  # [j][k][s]: plain floats build Pyomo rows faster
    gw = d.gamma_w.transpose(1, 2, 0).tolist()
    m.eq8_P = pyo.Constraint(m.IJK, rule=lambda m, i, j, k: m.gamma_P[i, j, k] == sum(g * m.y[i, s] for s, g in enumerate(gp[j][k]) if g),
                             doc="eq. 8 solved per slot: gamma_P = sum_s gamma_P(s) y_is")
    m.eq8_W = pyo.Constraint(m.IJK, rule=lambda m, i, j, k: m.gamma_W[i, j, k] == sum(g * m.y[i, s] for s, g in enumerate(gw[j][k]) if g),
                             doc="eq. 8 solved per slot: gamma_W = sum_s gamma_W(s) y_is")
    for name, what in zip("rstu", ("W gamma_W <= -eps (passes before I_j)", "W gamma_W >= W + eps (passes beyond T_j)",
                                   "gamma_P <= 0 (wall behind the camera)", "gamma_P >= 1 (wall beyond the marker)")):
        setattr(m, name, pyo.Var(m.IJK, domain=pyo.Binary, doc=f"eq. 9: {name}_ijk = 1 only if {what}"))
    m.eq9_r = pyo.Constraint(m.IJK, rule=lambda m, i, j, k: Wl[j] * m.gamma_W[i, j, k] + eps <= float(BM["r"][j, k]) * (1 - m.r[i, j, k]),
                             doc="eq. 9: r (W_j gamma_W + eps) <= 0 as big-M, M = max_s W_j gamma_W + eps")
    m.eq9_s = pyo.Constraint(m.IJK, rule=lambda m, i, j, k: Wl[j] * (m.gamma_W[i, j, k] - 1) - eps >= -float(BM["s"][j, k]) * (1 - m.s[i, j, k]),
                             doc="eq. 9: s (W_j (gamma_W - 1) - eps) >= 0 as big-M, M = max_s W_j + eps - W_j gamma_W")
    m.eq9_t = pyo.Constraint(m.IJK, rule=lambda m, i, j, k: m.gamma_P[i, j, k] <= float(BM["t"][j, k]) * (1 - m.t[i, j, k]),
                             doc="eq. 9: t gamma_P <= 0 as big-M, M = max_s gamma_P")
    m.eq9_u = pyo.Constraint(m.IJK, rule=lambda m, i, j, k: m.gamma_P[i, j, k] - 1 >= -float(BM["u"][j, k]) * (1 - m.u[i, j, k]),
                             doc="eq. 9: u (gamma_P - 1) >= 0 as big-M, M = max_s 1 - gamma_P")
    m.eq9_rs = pyo.Constraint(m.IJK, rule=lambda m, i, j, k: m.r[i, j, k] + m.s[i, j, k] <= 1,
                              doc="eq. 9 (text): only one of r, s can be 1 (implied; stated so that r + s is binary)")
    m.eq9_tu = pyo.Constraint(m.IJK, rule=lambda m, i, j, k: m.t[i, j, k] + m.u[i, j, k] <= 1,
                              doc="eq. 9 (text): only one of t, u can be 1 (implied; stated so that t + u is binary)")
    m.pi = pyo.Var(m.IJK, bounds=(0, 1), doc="eq. 11: the product (r + s)(t + u), linearised exactly")
    m.eq11_pi1 = pyo.Constraint(m.IJK, rule=lambda m, i, j, k: m.pi[i, j, k] <= m.r[i, j, k] + m.s[i, j, k], doc="eq. 11: pi <= r + s")
    m.eq11_pi2 = pyo.Constraint(m.IJK, rule=lambda m, i, j, k: m.pi[i, j, k] <= m.t[i, j, k] + m.u[i, j, k], doc="eq. 11: pi <= t + u")
    m.eq11_pi3 = pyo.Constraint(m.IJK, rule=lambda m, i, j, k: m.pi[i, j, k] >= m.r[i, j, k] + m.s[i, j, k] + m.t[i, j, k] + m.u[i, j, k] - 1,
                                doc="eq. 11: pi >= (r + s) + (t + u) - 1")
    m.v = pyo.Var(m.I, m.K, domain=pyo.Binary, doc="eq. 11: v_ik = 1 only if no wall blocks the sight line")
    m.eq11 = pyo.Constraint(
        m.I, m.K,
        rule=lambda m, i, k: L * m.v[i, k] <= sum(m.r[i, j, k] + m.s[i, j, k] + m.t[i, j, k] + m.u[i, j, k] - m.pi[i, j, k] for j in m.J),
        doc="eq. 11: v <= (1/L) sum_j (r + s + t + u - (r + s)(t + u)), multiplied by L")


def _coverage(m, d: LiteralData, M: int) -> None:
    """Coverage, eqs. 12–13: q = a·b·c·φ·v, z and the objective."""
    import pyomo.environ as pyo

    K = d.shape[2]
    # --- coverage: eqs. 12–13 ---------------------------------------------------------------------
    m.q = pyo.Var(m.I, m.K, bounds=(0, 1), doc="eq. 12: the product a b c phi v, linearised exactly")
    m.eq12_q = pyo.ConstraintList(doc="eq. 12: q <= a, b, c, phi, v and q >= a + b + c + phi + v - 4")
    for i in range(M):
        for k in range(K):
            flags = (m.a[i, k], m.b[i, k], m.c[i, k], m.phi[i, k], m.v[i, k])
            for f in flags:
                m.eq12_q.add(m.q[i, k] <= f)
            m.eq12_q.add(m.q[i, k] >= sum(flags) - 4)
    m.z = pyo.Var(m.K, domain=pyo.Binary, doc="eq. 12: z_k = 1 if pose k sees at least one marker")
    m.eq12 = pyo.Constraint(m.K, rule=lambda m, k: m.z[k] <= sum(m.q[i, k] for i in m.I), doc="eq. 12: z_k <= sum_i a b c phi v")
    m.coverage = pyo.Objective(expr=sum(float(d.weight[k]) * m.z[k] for k in m.K), sense=pyo.maximize,
                               doc="eq. 13: max sum_k w_k z_k (the paper's w_k = 1)")


def _scenario_rules(m, sc, S: int, M: int, symmetry: bool) -> None:
    """The scenario's rules the paper does not state: the min separation, and the marker order (symmetry)."""
    import pyomo.environ as pyo

    # --- docs/reference/scenario.md rules the paper does not state: min separation; marker order (symmetry) ------------
    slots = site_of(sc).slots
    conflicts = slots.conflicts(sc.markers.min_separation_m) if len(slots) == S else np.empty((0, 2), dtype=int)
    m.separation = pyo.ConstraintList(doc="docs/reference/scenario.md: markers on one face at least min_separation_m apart")
    for p, q_ in conflicts:
        m.separation.add(sum(m.y[i, int(p)] + m.y[i, int(q_)] for i in m.I) <= 1)
    if sc.markers.min_separation_m > TOL:
        for s_ in range(S):
            m.separation.add(sum(m.y[i, s_] for i in m.I) <= 1)
    if symmetry and M > 1:
        m.order = pyo.Constraint(pyo.RangeSet(0, M - 2), rule=lambda m, i: sum(s * m.y[i, s] for s in m.S) <= sum(s * m.y[i + 1, s] for s in m.S),
                                 doc="markers are interchangeable: marker i takes a slot index <= marker i+1's (exact)")


def _add_indicator_rows(m, d: LiteralData, M: int, cover: bool) -> None:
    """flag ≤ Σ_{s ∈ ok} y_is, written over the complement (flag ≤ 1 − Σ_{s ∉ ok} y_is, as Σ_s y_is = 1)
    when that is shorter. Exact: at y = e_s the big-M row already forces the flag to 0 when s ∉ ok."""
    import pyomo.environ as pyo

    fl = sight_flags(d)
    S, L, K = d.shape
    m.indicator = pyo.ConstraintList(doc="valid inequalities: flag <= sum of the slots at which its eq. 7/9 condition holds")

    def add(flag, ok):
        yes, no = np.flatnonzero(ok), np.flatnonzero(~ok)
        for i in range(M):
            if len(no) == 0:
                continue
            if len(yes) <= len(no):
                m.indicator.add(flag[i] <= sum(m.y[i, int(s)] for s in yes))
            else:
                m.indicator.add(flag[i] <= 1 - sum(m.y[i, int(s)] for s in no))

    for k in range(K):
        for name in ("a", "b", "c"):
            if d.range_kind == "triangle" or name != "c":
                add([getattr(m, name)[i, k] for i in range(M)], fl[name][:, k])
        if cover:
            add([m.q[i, k] for i in range(M)], fl["seen"][:, k])
        for j in range(L):
            for name in "rstu":
                add([getattr(m, name)[i, j, k] for i in range(M)], fl[name][:, j, k].astype(bool))


def model_size(m) -> dict:
    """Variables (binary / continuous, fixed ones left out) and constraints of a Pyomo model."""
    import pyomo.environ as pyo

    n_bin = n_cont = 0
    for v in m.component_data_objects(pyo.Var, active=True):
        if v.fixed:
            continue
        if v.is_integer():
            n_bin += 1
        else:
            n_cont += 1
    n_con = sum(1 for _ in m.component_data_objects(pyo.Constraint, active=True))
    return {"variables": n_bin + n_cont, "binaries": n_bin, "continuous": n_cont, "constraints": n_con}
