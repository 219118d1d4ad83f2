"""The paper's flight study (§4.2, Figs. 10–13): a given layout against random and evenly spaced ones.

For every trajectory of the scenario and every Monte-Carlo run, the EKF flies with

* ``given`` — the layout under test (e.g. the certified MILP layout),
* ``random`` — M slots drawn uniformly at random, a fresh layout every run (the paper's baseline),
* ``even`` — M markers evenly spaced along the total length of the mountable faces (what a person
  would do by hand),

each with the given layout's marker types when it has them (a WhyCon marker is seen to 13 m, an
ArUco one to 4.4 m: the baselines get the same types, so only the placement differs),

with the same noise draws for every layout in a run (common random numbers: differences between
layouts are not noise). The numbers: mean position and yaw error with 95 % confidence intervals over
runs, their variance, the fraction of steps with no marker in view, the fraction of flights that
end lost (``lost_fraction``) and that are ever lost (``ever_lost_fraction``), the fraction of steps
lost (``time_lost_fraction``), the filter's re-initialisations (``recoveries``) and gate rejections,
and NEES/NIS consistency.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np
from scipy import stats

from markeropt.site.markers import Marker, marker_on_face, resolve_markers, resolve_types
from markeropt.localization.simulate import FilterSettings, fly, make_filter, marker_set, visible_markers
from markeropt.localization.trajectory import GroundTruth, sample_trajectory
from markeropt.localization.twin import twin_draws
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["random_layout", "even_layout", "LayoutRuns", "Study", "run_study", "consistency_bands"]


def random_layout(sc: "Scenario", M: int, rng: np.random.Generator, types=None) -> list[Marker]:
    """M distinct slots drawn uniformly at random (slots are ≥ slot spacing apart on a face); marker
    i of type ``types[i]`` when given (a typed layout's types, so only the placement differs)."""
    slots = site_of(sc).slots
    pick = np.sort(rng.choice(len(slots), size=M, replace=False))
    types = [None] * M if types is None else types
    return [marker_on_face(sc, int(slots.face[i]), float(slots.offset[i]), t) for i, t in zip(pick, types)]


def even_layout(sc: "Scenario", M: int, types=None) -> list[Marker]:
    """M markers evenly spaced along the total usable length of the mountable faces (marker i of type
    ``types[i]`` when given).

    The faces' usable stretches [m, W − m] are laid end to end in face order; marker i sits at
    (i + ½)·total/M along that line.
    """
    faces, m = site_of(sc).faces, sc.markers.edge_margin_m
    usable = np.maximum(faces.length - 2.0 * m, 0.0)
    ends = np.cumsum(usable)
    at = (np.arange(M) + 0.5) * ends[-1] / M
    f = np.searchsorted(ends, at, side="right").clip(0, len(faces) - 1)
    offset = m + at - (ends[f] - usable[f])
    types = [None] * M if types is None else types
    return [marker_on_face(sc, int(fi), float(o), t) for fi, o, t in zip(f, offset, types)]


@dataclass(frozen=True, eq=False)
class LayoutRuns:
    """All flights of one layout: per trajectory, arrays of shape (runs, steps).

    ``markers`` is the layout (for ``random``, the first run's, for drawing). ``twin_nees``,
    ``twin_nis``: with ``run_study(..., twin_draws=B)``, per trajectory (B, steps) the NEES and NIS
    of the flights' linear-Gaussian twins summed over the runs (:mod:`~markeropt.localization.twin`).
    """

    name: str
    markers: tuple
    position_error: list
    yaw_error_deg: list
    n_seen: list
    nees: list
    nis: list
    lost_m: float
    twin_nees: list | None = None
    twin_nis: list | None = None
    recoveries: list | None = None  # per trajectory (runs,) re-initialisations of each flight
    runaways: list | None = None  # per trajectory (runs,) restarts of each flight after a runaway estimate
    rejected: list | None = None  # per trajectory (runs, steps) markers rejected by the gate

    @property
    def runs(self) -> int:
        return self.position_error[0].shape[0]

    def _per_run(self, arrays) -> np.ndarray:
        return np.concatenate(arrays, axis=1).mean(axis=1)  # every step of every trajectory, per run

    def summary(self) -> dict:
        """The numbers of the study for this layout (keys of ``--json``), with 95 % intervals."""
        with np.errstate(invalid="ignore", over="ignore"):  # a diverged filter makes some of them ∞
            return self._summary()

    def _summary(self) -> dict:
        runs = self.runs
        pos, yaw = self._per_run(self.position_error), self._per_run(self.yaw_error_deg)
        blind = self._per_run([n == 0 for n in self.n_seen])
        ever_lost = np.stack([e.max(axis=1) > self.lost_m for e in self.position_error], axis=1)  # (runs, traj)
        end_lost = np.stack([e[:, -1] > self.lost_m for e in self.position_error], axis=1)
        n_lost, n_flights, n_ever = int(end_lost.sum()), end_lost.size, int(ever_lost.sum())
        time_lost = self._per_run([e > self.lost_m for e in self.position_error])
        rec = np.stack(self.recoveries, axis=1) if self.recoveries is not None else np.zeros_like(end_lost, dtype=int)
        run = np.stack(self.runaways, axis=1) if self.runaways is not None else np.zeros_like(end_lost, dtype=int)
        rej = (float(np.concatenate(self.rejected, axis=1).sum() / max(1, np.concatenate(self.n_seen, axis=1).sum()))
               if self.rejected is not None else None)
        all_pos = np.concatenate(self.position_error, axis=1)
        all_yaw = np.concatenate(self.yaw_error_deg, axis=1)
        all_n = np.concatenate(self.n_seen, axis=1)
        nees_ok, nis_ok = self.consistency()
        return {
            "mean_position_error_m": float(pos.mean()),
            "mean_position_error_ci95_m": _mean_interval(pos),
            "median_position_error_m": float(np.median(all_pos)),
            "position_error_var_m2": float(all_pos.var()),
            "mean_yaw_error_deg": float(yaw.mean()),
            "mean_yaw_error_ci95_deg": _mean_interval(yaw),
            "median_yaw_error_deg": float(np.median(all_yaw)),
            "yaw_error_var_deg2": float(all_yaw.var()),
            "blind_fraction": float(blind.mean()),
            "median_position_error_blind_m": _median(all_pos[all_n == 0]),
            "median_position_error_in_view_m": _median(all_pos[all_n > 0]),
            "mean_markers_in_view": float(all_n.mean()),
            "two_or_more_in_view_fraction": float((all_n >= 2).mean()),
            "blind_fraction_ci95": _mean_interval(blind),
            "lost_fraction": n_lost / n_flights,
            "lost_fraction_ci95": _wilson(n_lost, n_flights),
            "ever_lost_fraction": n_ever / n_flights,
            "ever_lost_fraction_ci95": _wilson(n_ever, n_flights),
            "time_lost_fraction": float(time_lost.mean()),
            "time_lost_fraction_ci95": _mean_interval(time_lost),
            "recoveries": int(rec.sum()),
            "recoveries_per_flight": float(rec.mean()),
            "recovered_flights_fraction": float((rec > 0).mean()),
            "runaway_restarts": int(run.sum()),
            "runaway_flights_fraction": float((run > 0).mean()),
            "gate_rejected_fraction": rej,
            "lost_threshold_m": self.lost_m,
            "nees_in_band_fraction": nees_ok,
            "nis_in_band_fraction": nis_ok,
            **({"consistency_test": self.consistency_test()} if self.twin_nees is not None else {}),
            "runs": runs,
            "flights": n_flights,
        }

    def consistency(self, level: float = 0.95) -> tuple[float | None, float | None]:
        """Share of in-view steps whose run-averaged NEES / NIS lies inside its two-sided χ² band
        (see :func:`consistency_bands`; None when no step qualifies)."""
        c = consistency_bands(self.nees, self.nis, self.n_seen, level)
        return c["nees_in"], c["nis_in"]

    def consistency_test(self, level: float = 0.95) -> dict:
        """The in-band shares of :meth:`consistency` against those of a consistent filter on the same
        flights — the flights' linear-Gaussian twins (:mod:`~markeropt.localization.twin`; the study
        run with ``twin_draws`` > 0).

        Returns, for ``"nees"`` and ``"nis"``: ``in_band_fraction`` (the filter's share),
        ``twin_mean`` and ``twin_q05`` (the twins' mean share and its 5 % quantile: a consistent
        filter scores below it once in 20 studies) and ``p_value`` = the share of twins scoring no
        more than the filter (one-sided: consistency is rejected at 5 % when p < 0.05; it resolves to
        1/``draws``, so 0 means "none of the twins scored as low"); ``draws``.
        """
        from markeropt.errors import LocalizationError

        if self.twin_nees is None:
            raise LocalizationError("the study kept no twins: run it with twin_draws > 0", key="twin_draws")
        mine = consistency_bands(self.nees, self.nis, self.n_seen, level)
        twins = _band_shares(self.twin_nees, self.twin_nis, self.n_seen, level)
        out = {"draws": int(self.twin_nees[0].shape[0])}
        for q in ("nees", "nis"):
            o, t = mine[f"{q}_in"], twins[f"{q}_in"]
            if o is None:
                out[q] = None
                continue
            t = np.asarray(t, float)
            out[q] = {"in_band_fraction": o, "twin_mean": float(t.mean()), "twin_q05": float(np.quantile(t, 0.05)),
                      "p_value": float(np.mean(t <= o))}
        return out

    def mean_curves(self):
        """Per step along the trajectories laid end to end: mean and std over runs of both errors."""
        pos = np.concatenate(self.position_error, axis=1)
        yaw = np.concatenate(self.yaw_error_deg, axis=1)
        return pos.mean(axis=0), pos.std(axis=0), yaw.mean(axis=0), yaw.std(axis=0)


def consistency_bands(nees, nis, n_seen, level: float = 0.95) -> dict:
    """NEES and NIS of N Monte-Carlo runs against their two-sided ``level`` χ² bands.

    ``nees``, ``nis``, ``n_seen``: per flight, arrays (runs, steps). At each step the NEES summed
    over the N runs is χ² with 6N dof if the filter is consistent; the NIS summed over the runs
    is χ² with Σ n dof (n markers in view per run). Counted steps ("while markers are in view"):
    for NEES the steps at which every run sees ≥ 1 marker (for a fixed layout the views depend on
    the true pose only, so these are the steps at which the layout is in sight at all); for NIS
    the steps at which some run does. Nothing else is left out: a run whose filter has lost track
    counts like any other (a NaN NEES — a singular P — counts as above the band).

    Returns the shares of counted steps inside (``nees_in``, ``nis_in``), above (``*_above``:
    overconfident) and below (``*_below``: too cautious) the band, and the counts (``*_steps``).
    What share a consistent filter scores on the same flights: :meth:`LayoutRuns.consistency_test`.
    """
    with np.errstate(invalid="ignore"):
        sums = [(ne.sum(axis=0), np.where(n > 0, ni, 0.0).sum(axis=0)) for ne, ni, n in zip(nees, nis, n_seen)]
    out = _band_shares([a for a, _ in sums], [b for _, b in sums], n_seen, level)
    return {k: v if v is None or k.endswith("_steps") else float(v) for k, v in out.items()}


def _band_shares(nees_sums, nis_sums, n_seen, level: float = 0.95) -> dict:
    """:func:`consistency_bands` from the run sums: per flight the NEES and NIS summed over the runs,
    arrays (..., steps) — leading axes (the twin's draws) are kept in the shares."""
    lo_q, hi_q = (1 - level) / 2, (1 + level) / 2
    acc = {}
    for ne, ni, n in zip(nees_sums, nis_sums, n_seen):
        runs = n.shape[0]
        every = (n > 0).all(axis=0)
        s = ne[..., every]
        lo, hi = stats.chi2.ppf(lo_q, 6 * runs), stats.chi2.ppf(hi_q, 6 * runs)
        above = ~(s <= hi)  # NaN counts as above
        below = s < lo
        _add(acc, "nees", ~above & ~below, above, below)
        dof = n.sum(axis=0)
        some = dof > 0
        # a run with nothing in view adds nothing; a NaN NIS with markers in view counts as above, as for NEES
        s, d = ni[..., some], dof[some]
        lo, hi = stats.chi2.ppf(lo_q, d), stats.chi2.ppf(hi_q, d)
        _add(acc, "nis", (s >= lo) & (s <= hi), ~(s <= hi), s < lo)
    out = {}
    for q in ("nees", "nis"):
        n = acc.get(f"{q}_steps", 0)
        for k in ("in", "above", "below"):
            out[f"{q}_{k}"] = acc[f"{q}_{k}"] / n if n else None
        out[f"{q}_steps"] = n
    return out


def _add(acc: dict, q: str, inside, above, below) -> None:
    for k, v in (("in", inside), ("above", above), ("below", below)):
        acc[f"{q}_{k}"] = acc.get(f"{q}_{k}", 0) + v.sum(axis=-1)
    acc[f"{q}_steps"] = acc.get(f"{q}_steps", 0) + inside.shape[-1]


def _median(v: np.ndarray) -> float | None:
    return float(np.median(v)) if v.size else None


def _mean_interval(per_run: np.ndarray) -> list[float]:
    """95 % interval of the mean of ``per_run``: the bias-corrected and accelerated bootstrap (9,999
    resamples, seeded: the same data give the same interval). Its ends are quantiles of resampled
    means, so an error or a fraction never gets an interval outside what its runs can take (a
    t-interval on a skewed error went below zero)."""
    n = len(per_run)
    m = float(per_run.mean()) if n else math.nan
    if n < 2 or np.ptp(per_run) == 0:
        return [m, m]
    if not np.isfinite(per_run).all():  # an overflowed filter: the mean is unbounded above
        return [float(np.min(per_run)), math.inf]
    with np.errstate(all="ignore"):
        res = stats.bootstrap((per_run,), np.mean, n_resamples=9999, confidence_level=0.95, method="BCa",
                              vectorized=True, random_state=np.random.default_rng(0))
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if not (math.isfinite(lo) and math.isfinite(hi)):  # BCa undefined (e.g. one run apart): percentiles
        lo, hi = np.percentile(np.mean(np.random.default_rng(0).choice(per_run, (9999, n)), axis=1), [2.5, 97.5])
    return [min(float(lo), m), max(float(hi), m)]


def _wilson(k: int, n: int, z: float = 1.959963984540054) -> list[float]:
    """Wilson score interval of a proportion k/n."""
    p = k / n
    den = 1 + z**2 / n
    c = (p + z**2 / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / den
    return [max(0.0, c - half), min(1.0, c + half)]


@dataclass(frozen=True, eq=False)
class Study:
    """The result of :func:`run_study`: one :class:`LayoutRuns` per layout name, and the setup."""

    scenario: str
    M: int
    truths: tuple
    layouts: dict
    settings: FilterSettings
    seed: int
    info: dict = field(default_factory=dict)
    #: "complete", or "interrupted": Ctrl-C stopped the study and the runs done are kept
    status: str = "complete"
    #: runs flown of each layout (fewer than asked when interrupted)
    runs: int = 0

    def to_dict(self) -> dict:
        """The ``--json`` document: ``{"layouts": {NAME: {...}}}`` plus the setup."""
        return {
            "scenario": self.scenario,
            "M": self.M,
            "status": self.status,
            "runs": self.runs,
            "seed": self.seed,
            "trajectories": [t.name for t in self.truths],
            "settings": {k: getattr(self.settings, k) for k in self.settings.__dataclass_fields__},
            "layouts": {name: _finite(lr.summary()) for name, lr in self.layouts.items()},
            **self.info,
        }


def _finite(d):
    """JSON has no infinity: a mean over a flight whose filter overflowed is written as null."""
    if isinstance(d, dict):
        return {k: _finite(v) for k, v in d.items()}
    if isinstance(d, list):
        return [_finite(v) for v in d]
    return None if isinstance(d, float) and not math.isfinite(d) else d


def _fly_runs(sc: "Scenario", name: str, runs, M: int, fixed, seed: int, settings: FilterSettings, truths, types=None,
              twin: int = 0) -> dict:
    """Monte-Carlo runs ``runs`` of layout ``name`` over every trajectory: per trajectory, per run, the
    errors, views, NEES and NIS; with ``twin`` = B > 0 also B twins of every flight, their NEES and
    NIS summed over the runs. A pure function of its arguments (one task of :func:`run_study`)."""
    from markeropt.site.site import resident

    sc = resident(sc)
    acc = {k: [[] for _ in truths] for k in ("pos", "yaw", "n", "nees", "nis", "rec", "rej", "run")}
    acc["twin"] = [[0.0, 0.0] for _ in truths]
    first = None
    vis_fixed = None
    ekf = make_filter(sc, settings)  # one filter, reset per flight: its compiled steps stay bound
    for r in runs:
        lay = random_layout(sc, M, np.random.default_rng([seed, r, 2**31 - 1]), types) if name == "random" else fixed
        ms = marker_set(sc, lay)
        if first is None:
            first = tuple(lay)
        if name == "random" or vis_fixed is None:  # a fixed layout's views do not change between runs
            vis_fixed = [visible_markers(sc, ms, t.xy, t.yaw) for t in truths]
        for j, truth in enumerate(truths):
            f = fly(sc, ms, truth, settings, np.random.default_rng([seed, r, j]), visible=vis_fixed[j], ekf=ekf,
                    record=twin > 0)
            if twin:  # the twins draw from a stream of their own: the flights stay those of a study without them
                with np.errstate(all="ignore"):
                    ne, ni = twin_draws(f.linearization, f.P, twin, np.random.default_rng([seed, r, j, 2**31 - 2]))
                acc["twin"][j][0] = acc["twin"][j][0] + ne
                acc["twin"][j][1] = acc["twin"][j][1] + np.where(f.n_seen > 0, ni, 0.0)
            acc["pos"][j].append(f.position_error)
            acc["yaw"][j].append(f.yaw_error_deg)
            acc["n"][j].append(f.n_seen)
            with np.errstate(all="ignore"):
                acc["nees"][j].append(f.nees)
            acc["nis"][j].append(f.nis)
            acc["rec"][j].append(f.recoveries)
            acc["run"][j].append(f.runaways)
            acc["rej"][j].append(f.rejected if f.rejected is not None else np.zeros(len(f.nis), dtype=int))
    acc["first"] = first
    return acc


def run_study(sc: "Scenario", markers, *, runs: int = 50, seed: int = 0, settings: FilterSettings | None = None,
              truths: list[GroundTruth] | None = None, layouts=("given", "random", "even"), executor=None,
              twin_draws: int = 0, progress: Callable[[dict], None] | None = None,
              stop: Callable[[], bool] | None = None) -> Study:
    """Fly every trajectory ``runs`` times with the given, random and even layouts of M = len(markers).

    ``markers``: a :class:`~markeropt.placement.result.Placement`, :class:`~markeropt.site.markers.Marker` objects,
    layout dicts (docs/reference/layout_file.md) or (face, offset) pairs.

    Seeds: run r draws its noise from ``default_rng([seed, r, trajectory])`` for every layout; the
    random layout of run r from ``default_rng([seed, r, 2**31 - 1])``. Every flight depends on its
    seeds only, so with ``executor`` (any :class:`concurrent.futures.Executor`, e.g. Dask's) the runs
    of each layout are split into tasks and the study is the same as the serial one (the twins' run
    sums up to rounding: they are added in task order). Ctrl-C (``KeyboardInterrupt``) stops the
    study: it returns with ``status = "interrupted"`` and the spans of runs every layout has flown
    (``runs`` says how many), or re-raises when there is none. ``progress``, if given, is called
    with ``{"runs_done", "runs"}`` each time every layout has flown another span of runs; ``stop``,
    if given, is asked after each task and ends the study as Ctrl-C does when it says True (the
    command line's way: its signals are only recorded meanwhile, for an interrupt raised inside
    CasADi's or HiGHS's native code surfaces as a ``SystemError``).

    ``twin_draws`` = B > 0: every flight also records its filter's linearisation and draws B
    linear-Gaussian twins (:mod:`~markeropt.localization.twin`, own seeds ``[seed, r, trajectory,
    2**31 − 2]``), for ``LayoutRuns.consistency_test``: what share of steps a consistent filter
    keeps inside the χ² bands on these flights (needs ``iterations = 1``, no batch first fix).
    """
    from markeropt.errors import LocalizationError
    from markeropt.parallel import executor_workers, imap_ordered

    settings = settings or FilterSettings()
    if truths is None:
        if not sc.trajectories:
            raise LocalizationError("the scenario has no [[trajectory]] table to fly", path=sc.source, key="trajectory")
        truths = [sample_trajectory(tr, settings.dt) for tr in sc.trajectories]
    markers = getattr(markers, "markers", markers)  # a Placement, or its markers
    markers = list(markers)
    face, offset = resolve_markers(sc, markers)  # Marker objects, layout dicts or (face, offset)
    # a typed layout keeps its types (each seen within its range); random and even get the same ones
    types = [None if k < 0 else sc.marker_types[k].name for k in resolve_types(sc, markers)]
    given = [marker_on_face(sc, int(f), float(o), t) for f, o, t in zip(face, offset, types)]
    M = len(given)
    fixed = {"given": given, "even": even_layout(sc, M, types) if M else []}
    # spans of runs (ten serially, about four per worker on an executor), each flown by every layout in
    # turn: a study stopped by Ctrl-C keeps the spans every layout has flown, so the layouts still
    # compare run for run
    per = 10 if executor is None else -(-4 * executor_workers(executor) // max(1, len(layouts)))
    pieces = max(1, min(runs, per))
    bounds = np.linspace(0, runs, pieces + 1).round().astype(int)
    spans = [range(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    if isinstance(twin_draws, bool) or not isinstance(twin_draws, (int, np.integer)) or twin_draws < 0:
        raise LocalizationError(f"must be a whole number ≥ 0, not {twin_draws!r}", key="twin_draws")
    tasks = [(sc, name, rs, M, fixed.get(name), seed, settings, truths, types, int(twin_draws))
             for rs in spans for name in layouts]
    parts, status = [], "complete"
    try:
        for p in imap_ordered(_fly_runs, tasks, executor):
            parts.append(p)
            if progress is not None and len(parts) % len(layouts) == 0:
                progress({"runs_done": spans[len(parts) // len(layouts) - 1].stop, "runs": runs})
            if stop is not None and stop():
                status = "interrupted"
                break
    except KeyboardInterrupt:
        status = "interrupted"
    except SystemError as e:  # Ctrl-C raised inside a native call comes back wrapped
        if not isinstance(e.__cause__ or e.__context__, KeyboardInterrupt):
            raise
        status = "interrupted"
    done = len(parts) // len(layouts)
    if done == 0 and status == "interrupted":
        raise KeyboardInterrupt  # not one span flown by every layout: nothing to report
    out = {}
    for i, name in enumerate(layouts):
        mine = parts[i : done * len(layouts) : len(layouts)]
        stack = {k: [np.array([a for p in mine for a in p[k][j]]) for j in range(len(truths))]
                 for k in ("pos", "yaw", "n", "nees", "nis", "rec", "rej", "run")}
        first = mine[0]["first"] if mine else None
        twins = [[sum(p["twin"][j][i] for p in mine) for j in range(len(truths))] for i in (0, 1)] if twin_draws else (None, None)
        out[name] = LayoutRuns(name, first if first is not None else (), stack["pos"], stack["yaw"], stack["n"],
                               stack["nees"], stack["nis"], settings.lost_m, *twins,
                               recoveries=stack["rec"] if settings.recovering else None,
                               runaways=stack["run"] if settings.guarding else None,
                               rejected=stack["rej"] if settings.gating else None)
    return Study(sc.name, M, tuple(truths), out, settings, seed, status=status, runs=spans[done - 1].stop if done else 0)
