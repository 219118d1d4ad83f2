"""Large sites: the culled, streamed kernel equals the reference, the generator, and every part run on
a Dask LocalCluster equals the serial run (docs/scaling.md)."""
from __future__ import annotations

import json
import math
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import markeropt as mo
from markeropt.site import culling as C
from markeropt.site import visibility as V
from markeropt.cli.main import main
from markeropt.coverage.evaluate import SlotRuns, coverage_matrix, slot_runs
from markeropt.placement.curve import coverage_curve
from markeropt.errors import MarkeroptError
from markeropt.model.geometry import point_segment_distance
from markeropt.localization import FilterSettings, run_study, sample_trajectory
from markeropt.parallel import map_ordered
from markeropt.site import resident
from markeropt.io.scenario_file import load_scenario, scenario_from_dict
from markeropt.solvers.sa import simulated_annealing

from benchmarks.generate import generate, office, warehouse

MODELS = Path(__file__).resolve().parents[1] / "models"
FIELDS = ("pose", "face", "lo", "hi")


def _same(a, b) -> bool:
    return a.n_poses == b.n_poses and all(np.array_equal(getattr(a, f), getattr(b, f)) for f in FIELDS)


@pytest.fixture(scope="module")
def small_sites():
    return [generate("warehouse", 60, 3000, seed=2), generate("office", 80, 3000, seed=3)]


# ------------------------------------------------------------------------------ generator
def test_generator_is_seeded_and_writes_files_that_load_back_equal(tmp_path):
    assert warehouse(100, 5000, seed=4) == warehouse(100, 5000, seed=4)
    assert warehouse(100, 5000, seed=4) != warehouse(100, 5000, seed=5)
    for kind in ("warehouse", "office"):
        sc = generate(kind, 200, 20_000, seed=1, path=tmp_path / f"{kind}.toml")
        again = load_scenario(tmp_path / f"{kind}.toml")
        assert again == sc
        assert 150 <= len(mo.site_of(sc).walls) <= 250  # about the number of walls asked for
        assert 10_000 <= len(mo.site_of(sc).poses) <= 30_000  # and of poses
    big = scenario_from_dict(office(2000, 1000, seed=0))  # poses are made at load: keep them few here
    assert 1800 <= len(mo.site_of(big).walls) <= 2200


# --------------------------------------------------------------------------------- kernel
def test_culled_kernel_is_identical_to_the_reference(small_sites):
    for sc in small_sites:
        ref = V.seen_intervals(sc, cull=False)
        assert len(ref) > 1000
        assert _same(V.seen_intervals(sc), ref)


def test_culled_kernel_is_identical_for_unlimited_range_and_disc(small_sites):
    d = warehouse(40, 1500, seed=7)
    for camera in ({"range_m": "inf"}, {"range_m": 6.0, "range_model": "disc", "max_incidence_deg": 90.0}):
        sc = scenario_from_dict({**d, "camera": {**d["camera"], **camera}})
        assert _same(V.seen_intervals(sc), V.seen_intervals(sc, cull=False))


def test_small_blocks_give_the_same_intervals(small_sites, monkeypatch):
    sc = small_sites[1]
    ref = V.seen_intervals(sc)
    monkeypatch.setattr(C, "CHUNK_ELEMENTS", 500)  # many blocks per cell, many tasks
    assert _same(V.seen_intervals(sc), ref)


def test_wall_cells_lists_every_wall_within_the_radius():
    rng = np.random.default_rng(0)
    P = rng.uniform(0, 50, size=(400, 2))
    a = rng.uniform(0, 50, size=(300, 2))
    b = a + rng.normal(0, 4, size=(300, 2))
    radius = 5.0
    cells = C.wall_cells(P, a, b, radius)
    assert sorted(np.concatenate([ids for ids, _ in cells]).tolist()) == list(range(len(P)))
    listed = np.zeros((len(P), len(a)), dtype=bool)
    for ids, walls in cells:
        listed[np.ix_(ids, walls)] = True
    dist = np.column_stack([point_segment_distance(P, a[j], b[j]) for j in range(len(a))])
    assert listed[dist <= radius].all()  # never misses a wall within reach
    assert listed.mean() < 0.2  # and culls most of the others
    assert len(C.wall_cells(P, a, b, math.inf)) == 1  # unlimited range: one cell, every wall


def test_free_space_mask_with_the_grid_equals_testing_every_wall(small_sites):
    from markeropt.model.geometry import TOL, points_in_polygon
    from markeropt.site.poses import free_space_mask

    rng = np.random.default_rng(3)
    for sc in small_sites:
        lo, hi = sc.boundary.array.min(axis=0), sc.boundary.array.max(axis=0)
        xy = np.vstack([rng.uniform(lo, hi, size=(20_000, 2)), np.round(rng.uniform(lo, hi, size=(20_000, 2)) * 4) / 4])
        for clearance in (0.0, 0.3, 1.3):
            ref = points_in_polygon(xy, sc.boundary.points)
            for obs in sc.obstacles:
                ref &= ~points_in_polygon(xy, obs.points)
            for a, b in zip(mo.site_of(sc).walls.start, mo.site_of(sc).walls.end):  # every wall against every point
                d = point_segment_distance(xy, a, b)
                ref &= (d >= clearance - TOL) & (d > TOL)
            got = free_space_mask(sc, xy, clearance)
            assert ref.sum() > 1000 and np.array_equal(got, ref)


def test_coverage_matrix_does_not_depend_on_the_order_of_the_runs(small_sites):
    sc = small_sites[0]
    r = slot_runs(sc)
    perm = np.random.default_rng(1).permutation(len(r.pose))
    A = coverage_matrix(sc, r)
    B = coverage_matrix(sc, SlotRuns(r.pose[perm], r.first[perm], r.stop[perm], r.n_poses, r.n_slots))
    assert A.nnz > 0 and (A != B).nnz == 0 and A.has_canonical_format and A.data.max() == 1


# ------------------------------------------------------------------------------- plumbing
def test_executor_must_be_an_executor_and_tasks_keep_their_order():
    with pytest.raises(MarkeroptError, match="executor"):
        map_ordered(abs, [(-1,), (-2,)], executor="local")
    with ThreadPoolExecutor(2) as ex:
        assert map_ordered(pow, [(2, k) for k in range(20)], ex) == [2**k for k in range(20)]


def test_scenarios_pickle_as_file_content_and_resident_once(small_sites):
    """The derived arrays belong to the site, not the scenario: a task is sent the file's content only."""
    import copy
    import pickle

    sc = small_sites[0]
    mo.site_of(sc).visibility  # noqa: B018 — a big site for the original
    thin = pickle.loads(pickle.dumps(sc))
    assert thin == sc and len(pickle.dumps(sc)) < len(pickle.dumps(mo.site_of(sc).visibility)) / 10
    held = resident(thin)
    assert resident(copy.deepcopy(sc)) is held  # a second copy of the same scenario reuses the first
    assert resident(sc) is sc  # the caller's own scenario, site and all, is used as it is


# ------------------------------------------------------------------------------ on Dask
@pytest.fixture(scope="module")
def dask_client():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                       silence_logs=50)
    client = distributed.Client(cluster)
    yield client
    client.close()
    cluster.close()


def test_visibility_on_dask_equals_serial(small_sites, dask_client, monkeypatch):
    sc = small_sites[1]
    ref = V.seen_intervals(sc)
    monkeypatch.setattr(C, "CHUNK_ELEMENTS", 20_000)  # enough tasks for both workers
    assert len(C.kernel_tasks(mo.site_of(sc).kernel_site, mo.site_of(sc).poses, True, 2)) >= 4
    assert _same(V.seen_intervals(sc, executor=dask_client.get_executor()), ref)


@pytest.mark.slow
def test_curve_and_sa_restarts_on_dask_equal_serial(dask_client):
    sc = mo.load_scenario(MODELS / "room1.toml")
    ex = dask_client.get_executor()
    serial, dist = coverage_curve(sc, [1, 3]), coverage_curve(sc, [1, 3], executor=ex)
    for a, b in zip(serial, dist):
        assert a.status == b.status and a.info["slot_status"] == b.info["slot_status"] == "optimal"
        assert (a.markers, a.coverage, a.bound) == (b.markers, b.coverage, b.bound)
    best1, runs1 = simulated_annealing(sc, 3, restarts=4, iterations=300, seed=5)
    best2, runs2 = simulated_annealing(sc, 3, restarts=4, iterations=300, seed=5, executor=ex)
    assert [(r.covered_weight, r.face.tolist(), r.offset.tolist()) for r in runs1] == \
           [(r.covered_weight, r.face.tolist(), r.offset.tolist()) for r in runs2]
    a = mo.solve_placement(sc, 3, method="sa", restarts=3, iterations=300, seed=1)
    b = mo.solve_placement(sc, 3, method="sa", restarts=3, iterations=300, seed=1, executor=ex)
    assert (a.markers, a.coverage, a.info["run_coverage"]) == (b.markers, b.coverage, b.info["run_coverage"])


def test_flight_study_on_dask_equals_serial(dask_client):
    sc = mo.load_scenario(MODELS / "room1.toml")
    markers = mo.solve_placement(sc, 4, method="greedy").markers
    truths = [sample_trajectory(t) for t in sc.trajectories[:1]]
    kw = dict(runs=4, seed=3, settings=FilterSettings(), truths=truths)
    one = run_study(sc, markers, **kw).to_dict()
    two = run_study(sc, markers, executor=dask_client.get_executor(), **kw).to_dict()
    assert json.dumps(one) == json.dumps(two)


@pytest.mark.slow
def test_cli_curve_with_dask_prints_the_serial_table(dask_client, tmp_path, capsys):
    path = MODELS / "room1.toml"
    assert main(["-q", "curve", str(path), "--M", "1:2", "--json", str(tmp_path / "a.json")]) == 0
    serial = capsys.readouterr().out
    assert main(["-q", "curve", str(path), "--M", "1:2", "--json", str(tmp_path / "b.json"),
                 "--dask", dask_client.scheduler.address]) == 0
    dist = capsys.readouterr().out
    strip = lambda out: [line.rsplit(None, 1)[0] for line in out.strip().splitlines()]  # noqa: E731 — drop time
    assert strip(serial) == strip(dist)
    a, b = (json.loads((tmp_path / f).read_text())["results"] for f in ("a.json", "b.json"))
    assert [r["markers"] for r in a] == [r["markers"] for r in b]


def test_a_floors_parts_on_dask_equal_serial(dask_client):
    from markeropt.candidates.candidates import slot_candidates
    from markeropt.formulations.cover import reduce_cover
    from markeropt.solvers.decompose import solve_decomposed
    from tests.test_decompose import ENGINE, rooms

    cand = slot_candidates(rooms(3))
    model = reduce_cover(cand)
    faces = cand.face[model.columns]
    serial = solve_decomposed(model, 10, ENGINE, mip_rel_gap=1e-9, faces=faces)
    dist = solve_decomposed(model, 10, ENGINE, mip_rel_gap=1e-9, faces=faces, executor=dask_client.get_executor())
    assert serial.status == dist.status == "optimal" and serial.info["part_solves"] > 0
    assert (dist.objective, dist.bound) == (serial.objective, serial.bound)
    assert np.array_equal(dist.columns, serial.columns) and dist.info == serial.info


@pytest.mark.slow
def test_a_floors_parts_on_four_dask_workers_equal_serial():
    # four rooms behind closed walls: four parts, a task for each worker in every round
    distributed = pytest.importorskip("distributed")
    from tests.test_decompose import rooms

    sc = rooms(4)
    serial = mo.solve_placement(sc, 10, time_limit=300, mip_rel_gap=1e-9, decompose=True)
    with distributed.LocalCluster(n_workers=4, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=50) as cluster, distributed.Client(cluster) as client:
        dist = mo.solve_placement(sc, 10, time_limit=300, mip_rel_gap=1e-9, decompose=True,
                                  executor=client.get_executor())
    assert serial.status == dist.status == "optimal" and len(serial.info["decomposition"]["parts"]) == 4
    assert (dist.coverage, dist.bound) == (serial.coverage, serial.bound)
    assert [m.to_dict() for m in dist.markers] == [m.to_dict() for m in serial.markers]
