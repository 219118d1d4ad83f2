"""The paper's MINLP (eqs. 2–13) as the paper writes it: λ continuous, every bilinear term kept.

For a global MINLP solver (SCIP through Pyomo's ``scip_direct``) on tiny instances: it settles what
the *continuous* optimum is — markers anywhere on the walls, not only at slots — and so how much the
slot discretisation of :mod:`markeropt.formulations.literal` loses.

Differences from the paper's text, all forced or exact (docs/formulation.md):

* G is indexed by mountable *faces* (a thin wall has two), not walls; eq. 2 sums over them.
* λ_i ∈ [m/W_j, 1 − m/W_j] on the chosen wall — the paper's [ε, 1 − ε] with the edge margin m.
* the front-face rule (docs/reference/visibility.md rule 1), implicit in the paper, is the flag φ_ik in eq. 12.
* γP, γW get bounds [−Γ, Γ] (a spatial branch-and-bound needs them). Eq. 8 has no solution when a
  sight line is parallel to a wall, and |γ| → ∞ near that, so positions whose sight lines are within
  about 1/Γ of parallel to some wall are cut off. Γ defaults to twice the largest |γ| at any slot, so
  every slot layout stays feasible and the continuous optimum is never below the slot optimum.
* the minimum separation of two markers on one face is a disjunction (big-M, linear), and the
  markers are ordered by face index (exact: they are interchangeable).
"""
from __future__ import annotations

from types import SimpleNamespace

from typing import TYPE_CHECKING

import numpy as np

from markeropt.model.geometry import TOL, cross2
from markeropt.formulations.literal import literal_data, require_point_model
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["default_gamma_bound", "build_continuous"]


def default_gamma_bound(sc: "Scenario") -> float:
    """Γ = max(10, 2 · the largest finite |γP|, |γW| of eq. 8 over every slot, wall and pose)."""
    d = literal_data(sc)
    g = np.concatenate([d.raw_gamma_p[~d.parallel], d.raw_gamma_w[~d.parallel]])
    g = g[np.isfinite(g)]
    return float(max(10.0, 2.0 * np.abs(g).max())) if len(g) else 10.0


def _gamma_bounds(faces, walls, P, margin: float, Gam: float):
    """Per (wall j, pose k): bounds on γP, γW of eq. 8 over every marker position X on every face.

    On one face, γ = num / den with den linear in X: monotone unless den changes sign, so its range is
    spanned by the values at the face's two mountable end points; where den changes sign the range is
    unbounded and [−Γ, Γ] is used. The union over faces is clipped to [−Γ, Γ]. Returns four (L, K) arrays.
    """
    e0 = faces.start + margin * faces.direction
    e1 = faces.start + (faces.length - margin)[:, None] * faces.direction
    I, E = walls.start, walls.end - walls.start
    rel = I[None, :, None, :] - P[None, None, :, :]  # (1, L, K, 2)
    out = []
    for pick in ("p", "w"):
        vals, dens = [], []
        for e in (e0, e1):
            D = (e[:, None, :] - P[None, :, :])[:, None, :, :]  # (F, 1, K, 2)
            den = cross2(D, E[None, :, None, :])
            num = cross2(rel, E[None, :, None, :]) if pick == "p" else cross2(rel, D)
            with np.errstate(divide="ignore", invalid="ignore"):
                vals.append(num / den)
            dens.append(den)
        ok = (dens[0] * dens[1] > 0) & np.isfinite(vals[0]) & np.isfinite(vals[1])
        lo = np.where(ok, np.minimum(vals[0], vals[1]), -Gam)
        hi = np.where(ok, np.maximum(vals[0], vals[1]), Gam)
        out += [np.clip(lo.min(axis=0), -Gam, Gam), np.clip(hi.max(axis=0), -Gam, Gam)]
    return out


def build_continuous(sc: "Scenario", M: int, *, gamma_bound: float | None = None):
    """The paper's MINLP over continuous λ as a Pyomo ``ConcreteModel`` (nonconvex, polynomial).

    Component names follow the paper as in :func:`markeropt.formulations.literal.build_literal`;
    every component's ``doc`` names its equation. A marker is a point: ``sc`` must be under the
    paper's point model (:func:`~markeropt.formulations.literal_data.require_point_model`).
    """
    require_point_model(sc)
    import pyomo.environ as pyo

    faces, walls, poses, cam = site_of(sc).faces, site_of(sc).walls, site_of(sc).poses, sc.camera
    F, L, K = len(faces), len(walls), len(poses)
    Gam = default_gamma_bound(sc) if gamma_bound is None else float(gamma_bound)
    d = literal_data(sc)  # A, B (eqs. 4–5) and the range kind, shared with the slot model
    P, A, B = d.P, d.A, d.B
    If, Ef, Wf = faces.start, faces.direction * faces.length[:, None], faces.length
    Iw, Ew, Ww = walls.start, walls.end - walls.start, walls.length
    eps, margin = d.eps, sc.markers.edge_margin_m
    m = pyo.ConcreteModel(name="paper eqs. 2-13, continuous lambda")
    m.I = pyo.RangeSet(0, M - 1, doc="markers i")
    m.F = pyo.RangeSet(0, F - 1, doc="mountable faces (the paper's walls j that take markers)")
    m.J = pyo.RangeSet(0, L - 1, doc="walls j (all of them block sight)")
    m.K = pyo.RangeSet(0, K - 1, doc="poses k")
    m.D = pyo.Set(initialize=[0, 1], doc="coordinates 1, 2")

    g = SimpleNamespace(P=P, A=A, B=B, If=If, Ef=Ef, Wf=Wf, Iw=Iw, Ew=Ew, Ww=Ww, eps=eps, margin=margin,
                        ends=np.vstack([If, If + Ef]), d=d, faces=faces, walls=walls, poses=poses, cam=cam, F=F, L=L, K=K,
                        Gam=Gam)  # the geometry every family of constraints reads
    _positions(m, g, sc, M)
    _field_of_view(m, g, sc, M)
    _front_and_incidence(m, g, sc, M)
    _line_of_sight(m, g, sc, M)
    _coverage(m, g, sc, M)
    _separation(m, g, sc, M)
    m.gamma_bound = Gam
    return m


def _positions(m, g, sc, M: int) -> None:
    """Marker positions, eqs. 2–3: G, λ within the edge margins, X (bilinear)."""
    import pyomo.environ as pyo

    If, Ef, Wf, margin, ends = g.If, g.Ef, g.Wf, g.margin, g.ends
    # eqs. 2–3
    m.G = pyo.Var(m.I, m.F, domain=pyo.Binary, doc="eq. 2: G_ij = 1 if marker i is on face j")
    m.eq2 = pyo.Constraint(m.I, rule=lambda m, i: sum(m.G[i, f] for f in m.F) == 1, doc="eq. 2: sum_j G_ij = 1")
    m.lam = pyo.Var(m.I, bounds=(0, 1), doc="eq. 3: lambda_i, position of marker i along its wall")
    m.lam_lo = pyo.Constraint(m.I, rule=lambda m, i: m.lam[i] >= sum(float(margin / Wf[f]) * m.G[i, f] for f in m.F),
                              doc="eq. 3: lambda_i >= eps, the edge margin m / W_j")
    m.lam_hi = pyo.Constraint(m.I, rule=lambda m, i: m.lam[i] <= 1 - sum(float(margin / Wf[f]) * m.G[i, f] for f in m.F),
                              doc="eq. 3: lambda_i <= 1 - eps, the edge margin m / W_j")
    lo, hi = ends.min(axis=0), ends.max(axis=0)
    m.X = pyo.Var(m.I, m.D, bounds=lambda m, i, q: (lo[q], hi[q]), doc="eq. 3: X_i, position of marker i")
    m.eq3 = pyo.Constraint(
        m.I, m.D,
        rule=lambda m, i, q: m.X[i, q] == sum(float(If[f, q]) * m.G[i, f] for f in m.F)
        + m.lam[i] * sum(float(Ef[f, q]) * m.G[i, f] for f in m.F),
        doc="eq. 3: X_i = sum_j G_ij I_j + lambda_i sum_j G_ij (T_j - I_j)  (bilinear)")


def _field_of_view(m, g, sc, M: int) -> None:
    """Field of view, eqs. 4–7: γA, γB (bounded at the face end points), the flags a, b, c."""
    import pyomo.environ as pyo

    P, A, B, ends, d, cam = g.P, g.A, g.B, g.ends, g.d, g.cam
    # eqs. 4–7: γ is linear in X, so its extremes over the faces are at face end points
    AP, BP = A - P, B - P
    det = cross2(AP, BP)
    Dend = ends[:, None, :] - P[None, :, :]
    ga = cross2(Dend, BP[None]) / det
    gb = cross2(AP[None], Dend) / det
    m.gamma_A = pyo.Var(m.I, m.K, bounds=lambda m, i, k: (ga[:, k].min(), ga[:, k].max()), doc="eq. 6: weight of PA")
    m.gamma_B = pyo.Var(m.I, m.K, bounds=lambda m, i, k: (gb[:, k].min(), gb[:, k].max()), doc="eq. 6: weight of PB")
    m.eq6 = pyo.Constraint(
        m.I, m.K, m.D,
        rule=lambda m, i, k, q: m.X[i, q] == float(P[k, q]) + float(AP[k, q]) * m.gamma_A[i, k] + float(BP[k, q]) * m.gamma_B[i, k],
        doc="eq. 6: X_i = P_k + gamma_A (A_k - P_k) + gamma_B (B_k - P_k)")
    m.a = pyo.Var(m.I, m.K, domain=pyo.Binary, doc="eq. 7: flag a")
    m.b = pyo.Var(m.I, m.K, domain=pyo.Binary, doc="eq. 7: flag b")
    m.c = pyo.Var(m.I, m.K, domain=pyo.Binary, doc="eq. 7: flag c (range)")
    m.eq7_a = pyo.Constraint(m.I, m.K, rule=lambda m, i, k: m.a[i, k] * m.gamma_A[i, k] >= 0, doc="eq. 7: a gamma_A >= 0")
    m.eq7_b = pyo.Constraint(m.I, m.K, rule=lambda m, i, k: m.b[i, k] * m.gamma_B[i, k] >= 0, doc="eq. 7: b gamma_B >= 0")
    R = cam.range_m

    def eq7_c(m, i, k):
        if d.range_kind == "triangle":
            return m.c[i, k] * (m.gamma_A[i, k] + m.gamma_B[i, k] - 1) <= 0
        if d.range_kind == "disc":
            return m.c[i, k] * (sum((m.X[i, q] - float(P[k, q])) ** 2 for q in m.D) - R * R) <= 0
        return m.c[i, k] == 1

    m.eq7_c = pyo.Constraint(m.I, m.K, rule=eq7_c, doc="eq. 7: c (gamma_A + gamma_B - 1) <= 0 (disc: c (|X - P|^2 - R^2) <= 0)")


def _front_and_incidence(m, g, sc, M: int) -> None:
    """The front face (docs/reference/visibility.md rule 1) and the incidence limit."""
    import pyomo.environ as pyo

    P, If, Wf, faces, cam, F, K = g.P, g.If, g.Wf, g.faces, g.cam, g.F, g.K
    # docs/reference/visibility.md rule 1: (P − X)·n = (P − I_f)·n_f on face f, whatever λ
    h = np.einsum("kfq,fq->kf", P[:, None, :] - If[None, :, :], faces.normal)
    u_along = np.einsum("kfq,fq->kf", P[:, None, :] - If[None, :, :], faces.direction)
    m.phi = pyo.Var(m.I, m.K, domain=pyo.Binary, doc="docs/reference/visibility.md rule 1 (implicit in the paper): marker i faces pose k")
    m.front = pyo.Constraint(m.I, m.K, rule=lambda m, i, k: m.phi[i, k] <= sum(m.G[i, f] for f in m.F if h[k, f] > TOL),
                             doc="front face: phi_ik <= sum of the faces pose k is in front of")
    if cam.max_incidence_deg < 90.0:
        tan_t = float(np.tan(np.radians(cam.max_incidence_deg)))
        m.incidence = pyo.Constraint(
            [(i, k, f) for i in range(M) for k in range(K) for f in range(F) if h[k, f] > TOL],
            rule=lambda m, i, k, f: m.phi[i, k] * m.G[i, f] * ((m.lam[i] * float(Wf[f]) - float(u_along[k, f])) ** 2 - float(h[k, f] * tan_t) ** 2) <= 0,
            doc="incidence limit: |o - u| <= h tan(theta) on the chosen face")


def _line_of_sight(m, g, sc, M: int) -> None:
    """Line of sight, eqs. 8–11: γP, γW (bilinear), the flags r, s, t, u and v."""
    import pyomo.environ as pyo

    P, Iw, Ew, Ww, eps, margin, faces, walls, L, Gam = g.P, g.Iw, g.Ew, g.Ww, g.eps, g.margin, g.faces, g.walls, g.L, g.Gam
    # eqs. 8–11
    m.IJK = pyo.Set(initialize=m.I * m.J * m.K, dimen=3)
    p_lo, p_hi, w_lo, w_hi = _gamma_bounds(faces, walls, P, margin, Gam)
    m.gamma_P = pyo.Var(m.IJK, bounds=lambda m, i, j, k: (p_lo[j, k], p_hi[j, k]), doc="eq. 8: gamma_P, along the sight line")
    m.gamma_W = pyo.Var(m.IJK, bounds=lambda m, i, j, k: (w_lo[j, k], w_hi[j, k]), doc="eq. 8: gamma_W, along wall j")
    m.eq8 = pyo.Constraint(
        m.IJK, m.D,
        rule=lambda m, i, j, k, q: float(P[k, q]) + m.gamma_P[i, j, k] * (m.X[i, q] - float(P[k, q]))
        == float(Iw[j, q]) + m.gamma_W[i, j, k] * float(Ew[j, q]),
        doc="eq. 8: P_k + gamma_P (X_i - P_k) = I_j + gamma_W (T_j - I_j)  (bilinear)")
    for name in "rstu":
        setattr(m, name, pyo.Var(m.IJK, domain=pyo.Binary, doc=f"eq. 9: flag {name}"))
    m.eq9_r = pyo.Constraint(m.IJK, rule=lambda m, i, j, k: m.r[i, j, k] * (float(Ww[j]) * m.gamma_W[i, j, k] + eps) <= 0,
                             doc="eq. 9: r (W_j gamma_W + eps) <= 0")
    m.eq9_s = pyo.Constraint(m.IJK, rule=lambda m, i, j, k: m.s[i, j, k] * (float(Ww[j]) * (m.gamma_W[i, j, k] - 1) - eps) >= 0,
                             doc="eq. 9: s (W_j (gamma_W - 1) - eps) >= 0")
    m.eq9_t = pyo.Constraint(m.IJK, rule=lambda m, i, j, k: m.t[i, j, k] * m.gamma_P[i, j, k] <= 0, doc="eq. 9: t gamma_P <= 0")
    m.eq9_u = pyo.Constraint(m.IJK, rule=lambda m, i, j, k: m.u[i, j, k] * (m.gamma_P[i, j, k] - 1) >= 0, doc="eq. 9: u (gamma_P - 1) >= 0")
    m.v = pyo.Var(m.I, m.K, domain=pyo.Binary, doc="eq. 11: v_ik = 1 only if no wall blocks the sight line")

    def eq11(m, i, k):
        r, s, t, u = m.r, m.s, m.t, m.u
        return m.v[i, k] <= (1.0 / L) * sum(
            r[i, j, k] + s[i, j, k] + t[i, j, k] + u[i, j, k] - (r[i, j, k] + s[i, j, k]) * (t[i, j, k] + u[i, j, k]) for j in m.J)

    m.eq11 = pyo.Constraint(m.I, m.K, rule=eq11, doc="eq. 11: v <= (1/L) sum_j (r + s + t + u - (r + s)(t + u))")


def _coverage(m, g, sc, M: int) -> None:
    """Coverage, eqs. 12–13: z and the objective."""
    import pyomo.environ as pyo

    poses = g.poses
    # eqs. 12–13
    m.z = pyo.Var(m.K, domain=pyo.Binary, doc="eq. 12: z_k = 1 if pose k sees at least one marker")
    m.eq12 = pyo.Constraint(m.K, rule=lambda m, k: m.z[k] <= sum(m.a[i, k] * m.b[i, k] * m.c[i, k] * m.phi[i, k] * m.v[i, k] for i in m.I),
                            doc="eq. 12: z_k <= sum_i a b c phi v")
    m.coverage = pyo.Objective(expr=sum(float(poses.weight[k]) * m.z[k] for k in m.K), sense=pyo.maximize,
                               doc="eq. 13: max sum_k w_k z_k")


def _separation(m, g, sc, M: int) -> None:
    """docs/reference/scenario.md: the min separation on one face (a disjunction) and the marker order (symmetry, exact)."""
    import pyomo.environ as pyo

    Wf, F = g.Wf, g.F
    # docs/reference/scenario.md: min separation on one face (disjunction), markers ordered by face (symmetry, exact)
    sep = sc.markers.min_separation_m
    if M > 1:
        pairs = [(i, i2, f) for i in range(M) for i2 in range(i + 1, M) for f in range(F)]
        m.omega = pyo.Var(pairs, domain=pyo.Binary, doc="separation: 1 if marker i lies after marker i' on face f")
        big = {f: float(Wf[f] + sep) for f in range(F)}
        m.separation = pyo.ConstraintList(doc="docs/reference/scenario.md: two markers on one face at least min_separation_m apart")
        for i, i2, f in pairs:
            off = big[f] * (2 - m.G[i, f] - m.G[i2, f])
            m.separation.add(float(Wf[f]) * (m.lam[i] - m.lam[i2]) >= sep - big[f] * (1 - m.omega[i, i2, f]) - off)
            m.separation.add(float(Wf[f]) * (m.lam[i2] - m.lam[i]) >= sep - big[f] * m.omega[i, i2, f] - off)
        m.order = pyo.Constraint(pyo.RangeSet(0, M - 2), rule=lambda m, i: sum(f * m.G[i, f] for f in m.F) <= sum(f * m.G[i + 1, f] for f in m.F),
                                 doc="markers are interchangeable: marker i's face index <= marker i+1's (exact)")
