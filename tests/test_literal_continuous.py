"""The paper's MINLP with continuous λ, solved globally by SCIP, against the slot optimum (tiny only)."""
from __future__ import annotations

import numpy as np
import pytest

import _factory

import markeropt as mo
from markeropt.coverage.evaluate import evaluate_coverage, marker_views
from markeropt.formulations.literal import literal_data
from markeropt.formulations.literal_continuous import build_continuous, default_gamma_bound
from markeropt.placement.literal import solve_literal, solve_literal_continuous

pytest.importorskip("pyscipopt")

GAMMA = 20.0  # bounds on γP, γW of eq. 8 (docs/formulation.md: SCIP needs them; larger is slower)


def micro():
    """A triangular room (3 walls), K random poses: SCIP proves it in 10–15 s (M = 1, 2). Under the
    paper's point model (``mo.paper_model``): the literal models test one point per marker."""
    return _factory.micro(paper=True)


def test_continuous_model_names_the_papers_components():
    sc = micro()
    m = build_continuous(sc, 2, gamma_bound=GAMMA)
    for name in ("G", "lam", "X", "gamma_A", "gamma_B", "a", "b", "c", "phi", "gamma_P", "gamma_W",
                 "r", "s", "t", "u", "v", "z", "eq2", "eq3", "eq6", "eq7_a", "eq8", "eq9_r", "eq11", "eq12"):
        assert hasattr(m, name), name
        assert "eq." in getattr(m, name).doc or "docs/" in getattr(m, name).doc
    assert m.gamma_bound == GAMMA
    assert default_gamma_bound(sc) >= 10.0


@pytest.mark.slow
@pytest.mark.parametrize("M", [1, 2])
def test_scip_continuous_optimum_is_at_least_the_slot_optimum(M):
    sc = micro()
    slot = solve_literal(sc, M, time_limit=60)
    compact = mo.solve_placement(sc, M)
    assert slot.status == compact.status == "optimal"
    assert slot.covered_weight == pytest.approx(compact.covered_weight)
    # the slot optimum's own sight lines stay within the γ bounds, so it is a point of the MINLP
    d = literal_data(sc)
    for s in slot.info["slots"]:
        g = np.concatenate([d.raw_gamma_p[s][~d.parallel[s]], d.raw_gamma_w[s][~d.parallel[s]]])
        assert np.abs(g).max() <= GAMMA
    cont = solve_literal_continuous(sc, M, time_limit=120, gamma_bound=GAMMA)
    assert cont.status == "optimal", cont.message
    assert cont.method == "minlp" and cont.info["formulation"] == "literal_continuous"
    assert cont.covered_weight >= slot.covered_weight - 1e-9
    assert cont.bound >= cont.coverage - 1e-9
    # both layouts, re-evaluated independently, give the coverage they report
    for res in (slot, cont):
        assert evaluate_coverage(sc, res.markers) == pytest.approx(res.coverage)
    assert cont.info["polished"]
    assert cont.covered_weight >= cont.info["model_covered_weight"] - 1e-9
    assert marker_views(sc, cont.markers).tolist() == cont.info["views"]
    assert len(cont.markers) == M
    if M == 2 and cont.markers[0].wall == cont.markers[1].wall and cont.markers[0].face == cont.markers[1].face:
        assert abs(cont.markers[0].offset_m - cont.markers[1].offset_m) >= sc.markers.min_separation_m - 1e-6
    margin = sc.markers.edge_margin_m
    for mk in cont.markers:
        f = mo.site_of(sc).faces.index(mk.wall, mk.face)
        assert margin - 1e-9 <= mk.offset_m <= mo.site_of(sc).faces.length[f] - margin + 1e-9
