"""Build small scenarios for tests from plain dicts (the file format of docs/reference/scenario_file.md)."""
from __future__ import annotations

import copy

from markeropt.io.scenario_file import scenario_from_dict

BOX = {
    "name": "box",
    "camera": {"fov_deg": 94.0, "range_m": 4.4},
    "poses": {"grid_m": 0.5, "headings": 8, "clearance_m": 0.3},
    "boundary": [{"points": [[0, 0], [6, 0], [6, 4], [0, 4]]}],
}


def scenario(extra: dict | None = None, path=None, **tables):
    """BOX with ``extra`` merged in (tables replaced key by key)."""
    d = copy.deepcopy(BOX)
    for k, v in {**(extra or {}), **tables}.items():
        if isinstance(v, dict) and isinstance(d.get(k), dict):
            d[k] = {**d[k], **v}
        else:
            d[k] = v
    return scenario_from_dict(d, path)


def micro(K: int = 6, seed: int = 1, paper: bool = False):
    """A triangular room (3 walls) with K random poses: small enough for SCIP's continuous MINLP.
    ``paper``: under the paper's point model (``mo.paper_model``), as the literal formulations need."""
    sc = scenario_from_dict({
        "name": "micro",
        "camera": {"fov_deg": 94.0, "range_m": 3.0},
        "markers": {"slot_spacing_m": 0.5},
        "poses": {"random": K, "seed": seed, "clearance_m": 0.3},
        "boundary": [{"points": [[0, 0], [4, 0], [3.2, 3]]}],
    })
    if paper:
        from markeropt.model.scenario import paper_model

        sc = paper_model(sc)
    return sc


def cover_model(R=40, C=12, density=0.25, seed=0, weights=None, conflicts=()):
    """A random covering model of R rows and C columns (every row sees a column); integer weights 1..5,
    or ``weights(rng, R)``."""
    import numpy as np
    import scipy.sparse as sp

    from markeropt.formulations.cover import CoverModel, _csr_to_runs

    rng = np.random.default_rng(seed)
    D = rng.random((R, C)) < density
    D[np.arange(R), rng.integers(0, C, R)] = True  # every row sees some column
    w = rng.integers(1, 6, R).astype(float) if weights is None else np.asarray(weights(rng, R), dtype=float)
    row, first, stop = _csr_to_runs(sp.csr_matrix(D.astype(float)))
    return CoverModel(weight=w, run_row=row, run_first=first, run_stop=stop, columns=np.arange(C),
                      conflicts=np.asarray(conflicts, dtype=np.int64).reshape(-1, 2),
                      row_of_pose=np.arange(R), total_weight=float(w.sum()))


def brute_force_optimum(model, M) -> float:
    """The best covered weight of any conflict-free set of M columns, by enumeration (the oracle)."""
    import itertools

    bad = {tuple(sorted(p)) for p in model.conflicts.tolist()}
    best = 0.0
    for S in itertools.combinations(range(model.n_cols), M):
        if any(tuple(sorted(p)) in bad for p in itertools.combinations(S, 2)):
            continue
        best = max(best, model.covered_weight(S))
    return best


def half_weights(rng, R):
    """Weights 1.5 and 1.0 mixed: layout values are multiples of 0.5, not integers."""
    import numpy as np

    return np.where(rng.random(R) < 0.5, 1.5, 1.0)


def tiny_room(**kw):
    """BOX with an obstacle, a thin wall, 0.6 m slots and a coarse pose grid: small enough for brute force."""
    base = dict(
        markers={"slot_spacing_m": 0.6},
        poses={"grid_m": 0.6, "headings": 6, "clearance_m": 0.3},
        obstacle=[{"points": [[2.5, 1.5], [3.3, 1.5], [3.3, 2.3], [2.5, 2.3]]}],
        wall=[{"from": [4.5, 0.0], "to": [4.5, 2.2]}],
        camera={"range_m": 3.0},
    )
    base.update(kw)
    return scenario(**base)


def slot_brute_force(sc, M) -> float:
    """Best covered weight over every M-subset of the slots that respects the min separation (the oracle)."""
    import itertools

    import markeropt as mo

    A = mo.coverage_matrix(sc).toarray().astype(bool)
    w = mo.site_of(sc).poses.weight
    conflicts = {tuple(p) for p in mo.site_of(sc).slots.conflicts(sc.markers.min_separation_m)}
    best = -1.0
    for S in itertools.combinations(range(A.shape[1]), M):
        if any((a, b) in conflicts for a, b in itertools.combinations(S, 2)):
            continue
        best = max(best, float(w[A[:, list(S)].any(axis=1)].sum()))
    return best
