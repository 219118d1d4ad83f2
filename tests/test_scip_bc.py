"""solver="scip": the group Benders cuts in SCIP's tree (markeropt/solvers/scip_bc.py) against brute
force on tiny rooms and tiny covering models, against our branch-and-cut on small rooms, under a time
limit, with integral and fractional weights (the absolute gap 0.999 only for integral ones)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import markeropt as mo
from markeropt.candidates.candidates import slot_candidates
from markeropt.errors import SolverError
from markeropt.formulations.cover import reduce_cover
from markeropt.solvers.greedy import greedy_swap, multi_start_swap
from markeropt.solvers.scip_bc import scip_branch_and_cut, wall_windows

from _factory import brute_force_optimum, cover_model, half_weights, slot_brute_force, tiny_room

ROOT = Path(__file__).resolve().parent.parent


_tiny = tiny_room  # tests/_factory.py


def _slot(res, key="covered_weight"):
    """The certified layout over the slots (before any polishing along the walls)."""
    return res.info.get(f"slot_{key}", getattr(res, key))


_brute_force = slot_brute_force  # tests/_factory.py


_model, _brute, _frac = cover_model, brute_force_optimum, half_weights  # tests/_factory.py



@pytest.mark.parametrize("M", [1, 2, 3])
def test_scip_equals_brute_force_on_a_tiny_room(M):
    sc = _tiny()
    res = mo.solve_placement(sc, M, solver="scip", polish=False)  # the engine on the slot MILP
    assert res.status == "optimal" and res.info["solver"] == "scip"
    assert _slot(res) == pytest.approx(_brute_force(sc, M), abs=1e-9)
    assert _slot(res, "coverage") - 1e-12 <= res.bound <= _slot(res, "coverage") * (1 + 1e-6) + 1e-12


def test_scip_respects_min_separation_and_is_optimal_under_conflicts():
    sc = _tiny(markers={"slot_spacing_m": 0.4, "min_separation_m": 0.9})
    assert len(mo.site_of(sc).slots.conflicts(0.9)) > 0
    res = mo.solve_placement(sc, 3, solver="scip")
    assert res.status == "optimal"
    assert _slot(res) == pytest.approx(_brute_force(sc, 3), abs=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("M", [2, 3, 4])
@pytest.mark.parametrize("weights", [None, _frac], ids=["integral", "fractional"])
def test_scip_on_covering_models_matches_brute_force(seed, M, weights):
    # the start is the first M columns, not greedy: SCIP itself has to find the optimum
    model = _model(seed=seed, conflicts=[(0, 1), (2, 5)], weights=weights)
    opt = _brute(model, M)
    start = np.array([c for c in range(model.n_cols) if c not in (1, 5)][:M])
    out = scip_branch_and_cut(model, M, start=start, n_groups=8)
    assert out.status == "optimal"
    assert out.objective == pytest.approx(opt, abs=1e-9)
    assert opt - 1e-9 <= out.bound <= opt * (1 + 1e-6) + 1e-9
    assert out.info["integral"] is (weights is None)


def test_fractional_interest_weight_turns_off_the_absolute_gap():
    # an [[interest]] weight 1.5: layout values are multiples of 0.5, so a gap of 0.999 would be wrong
    sc = _tiny(interest=[{"points": [[0, 0], [2.5, 0], [2.5, 2], [0, 2]], "weight": 1.5}])
    model = reduce_cover(slot_candidates(sc))
    assert not np.allclose(model.weight, np.round(model.weight))
    for M in (2, 3):
        out = scip_branch_and_cut(model, M, start=greedy_swap(model, M))
        assert out.info["integral"] is False and out.status == "optimal"
        assert out.objective == pytest.approx(_brute_force(sc, M), abs=1e-9)
        res = mo.solve_placement(sc, M, solver="scip")
        assert _slot(res) == pytest.approx(_brute_force(sc, M), abs=1e-9)


@pytest.mark.parametrize("path,M", [("models/ci/box4x3.toml", 3), ("models/ci/lroom.toml", 3),
                                    ("models/room2.toml", 3)])
def test_scip_and_branch_and_cut_agree_on_the_optimum(path, M):
    sc = mo.load_scenario(ROOT / path)
    a = mo.solve_placement(sc, M, solver="scip", time_limit=120, polish=False)  # the engines on the slot MILP
    b = mo.solve_placement(sc, M, solver="branch-and-cut", time_limit=120, polish=False)
    assert a.status == b.status == "optimal"
    assert _slot(a) == pytest.approx(_slot(b), abs=1e-9)


def test_one_second_limit_on_a_hard_instance_keeps_a_valid_bound():
    sc = mo.load_scenario(ROOT / "models" / "room1.toml")
    model = reduce_cover(slot_candidates(sc))
    M = 10
    start = multi_start_swap(model, M, starts=4)
    out = scip_branch_and_cut(model, M, start=start, time_limit=1.0)
    assert out.status == "time_limit"
    assert out.runtime_s < 10
    best_known = 0.79587 * model.total_weight  # docs/placement.md, room 1, M = 10
    assert out.bound >= best_known and out.bound >= out.objective >= model.covered_weight(start) - 1e-9
    assert len(out.columns) == M


def test_windows_lie_within_wall_segments():
    sc = mo.load_scenario(ROOT / "models" / "ci" / "box4x3.toml")
    cand = slot_candidates(sc)
    model = reduce_cover(cand)
    face = cand.face[model.columns]
    wins = wall_windows(model, 8, face)
    assert wins and all(2 <= len(w) <= 8 for w in wins)
    assert all(len(set(face[w])) == 1 for w in wins)
    assert sum(map(len, wall_windows(model, 8))) >= sum(map(len, wins))  # without faces: round corners
    assert all(np.all(np.diff(w) == 1) for w in wins)


def test_unknown_solver_is_refused():
    with pytest.raises(SolverError, match="scip"):
        mo.solve_placement(_tiny(), 2, solver="cplex")


def test_ctrl_c_is_interrupted_with_a_valid_bound(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "run.py"
    script.write_text(
        "import sys\n"
        f"sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "from test_scip_bc import _model\n"
        "from markeropt.solvers.greedy import greedy_swap\n"
        "from markeropt.solvers.scip_bc import scip_branch_and_cut\n"
        "model = _model(R=3000, C=150, density=0.04, seed=3)\n"
        "start = greedy_swap(model, 10)\n"
        "print('solving', flush=True)\n"
        "out = scip_branch_and_cut(model, 10, start=start, n_groups=64, time_limit=120)\n"
        "print(out.status, out.objective, out.bound, model.covered_weight(start), flush=True)\n")
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert proc.stdout.readline().strip() == "solving"
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    status, obj, bound, start = out.split()[-4:]
    assert status == "interrupted", out + err
    assert float(bound) >= float(obj) >= float(start)


@pytest.mark.parametrize("scip_defaults", [False, True])
@pytest.mark.parametrize("window", [None, 8, (8, 4)])
def test_every_setting_and_window_nesting_matches_brute_force(window, scip_defaults):
    # the present settings (SCIP's separators and heuristics off) and the first ones, with no window
    # counts, one size and nested sizes: all certify the brute-force optimum from a poor start
    model = _model(seed=3, conflicts=[(0, 1)])
    for M in (2, 3):
        out = scip_branch_and_cut(model, M, start=np.arange(M) + 2, n_groups=8, window=window,
                                  scip_defaults=scip_defaults)
        assert out.status == "optimal" and out.objective == pytest.approx(_brute(model, M), abs=1e-9)


def test_nested_windows_are_kept_once_and_the_longer_branched_first():
    from markeropt.solvers.scip_bc import _nested_windows

    sc = mo.load_scenario(ROOT / "models" / "room1.toml")
    cand = slot_candidates(sc)
    model = reduce_cover(cand)
    faces = cand.face[model.columns]
    wins, prio = _nested_windows(model, (8, 4), faces)
    assert len({tuple(w) for w in wins}) == len(wins)  # a short segment's window of 4 and of 8 is one
    by_len = {}
    for w, p in zip(wins, prio):
        by_len.setdefault(p, []).append(len(w))
    assert sorted(by_len) == [10, 11] and max(by_len[10]) <= 4 < max(by_len[11]) <= 8
    assert all(len(set(faces[w])) == 1 for w in wins)  # each window on one face


def test_a_signal_whose_handler_raises_stops_scip_cleanly():
    # the CLI's SIGTERM handler raises KeyboardInterrupt; raised inside a SCIP callback it used to
    # become "SCIP: unspecified error!" — now SCIP is asked to stop, the layout and bound are kept,
    # and the handler still gets the signal afterwards (the CLI's exit status 143 comes from it)
    import os
    import signal
    import threading

    got = []

    def handler(signum, frame):
        got.append(signum)
        raise KeyboardInterrupt

    sc = mo.load_scenario(ROOT / "models" / "room1.toml")
    cand = slot_candidates(sc)
    model = reduce_cover(cand)
    start = multi_start_swap(model, 10, starts=4)
    during = []  # the SIGTERM handler in force inside SCIP's callbacks (progress is called from them)
    old = signal.signal(signal.SIGTERM, handler)
    timer = threading.Timer(1.5, os.kill, (os.getpid(), signal.SIGTERM))
    try:
        timer.start()
        out = scip_branch_and_cut(model, 10, start=start, time_limit=60, faces=cand.face[model.columns],
                                  progress=lambda info: during.append(signal.getsignal(signal.SIGTERM)))
    finally:
        timer.cancel()
        signal.signal(signal.SIGTERM, old)
    assert during and all(h is not handler for h in during)  # no raising handler inside SCIP
    assert got == [signal.SIGTERM]
    assert out.status == "interrupted" and out.runtime_s < 30
    assert out.bound >= out.objective >= model.covered_weight(start) - 1e-9


@pytest.mark.parametrize("W", [1.0, 100.0, 11664.0, 1e5, 4e5, 9.98e5])
def test_a_stop_within_scips_absolute_gap_is_a_proof(W):
    from markeropt.solvers.benders import integrality_margin
    from markeropt.solvers.scip_bc import _absgap

    # SCIP stops when dual ≤ best + absgap; the proof needs ⌊dual + margin⌋ ≤ best (best an integer)
    best = np.floor(0.9 * W)
    gap = _absgap(W)
    assert gap > 0 and np.floor(best + gap + integrality_margin(W)) == best
    assert _absgap(2e6) == 0.0  # the margin would eat the weight unit: the relative gap instead


def test_room1_at_the_whycon_range_m7_is_certified_not_an_error(monkeypatch):
    # SCIP once stopped at its absolute gap 0.999 on room 1, M = 10 (paper model), 0.995 above the
    # incumbent: within SCIP's limit, not within the proof's margin (1e-6·W = 0.012), and the status
    # came back "error". The case is a "gaplimit" stop whose dual bound is above the incumbent by more
    # than the margin and the relative gap, so that only the integrality argument proves it: checked
    # below on the dual SCIP returns. In the default marker model ("whole") M = 10 now closes
    # ("optimal", dual = incumbent); M = 7 stops 0.615 above its incumbent 9987 (measured, threads = 1).
    from dataclasses import replace

    import markeropt.solvers.scip_bc as S
    from markeropt.solvers.benders import integrality_margin

    seen = {}
    outcome = S._outcome

    def spy(m, model, M, x, *args, **kw):
        out = outcome(m, model, M, x, *args, **kw)
        seen.update(dual=float(m.getDualbound()), best=out.objective, W=kw["W"])
        return out

    monkeypatch.setattr(S, "_outcome", spy)
    sc = mo.load_scenario(ROOT / "models" / "room1.toml")
    assert sc.markers.visibility == "whole"
    sc = replace(sc, camera=replace(sc.camera, range_m=13.181))
    r = mo.solve_placement(sc, 7, threads=1, polish=False)
    assert r.status == "optimal" and r.info["scip_status"] == "gaplimit"
    over = seen["dual"] - seen["best"]  # the corner case: neither the margin nor the relative gap covers it
    assert max(integrality_margin(seen["W"]), 1e-6 * seen["best"]) < over < S._absgap(seen["W"]), seen
    assert r.bound == r.coverage and r.covered_weight == 9987
