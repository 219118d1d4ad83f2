"""Simulated annealing over continuous wall positions — the paper's optimiser, kept as the baseline.

The state is the paper's decision (eqs. 2–3): for each marker i the wall choice G_ij (here the face)
and the position λ_i along it, held as the offset o_i = λ_i·W_j ∈ [m, W_j − m] (eq. 10). Two moves:

* **along the wall**: o_i ← o_i + σ·N(0, 1), reflected into [m, W − m] (λ_i changes, G_i stays);
* **jump**: marker i goes to a uniformly random point of all mountable wall length (G_i changes).

A move that brings two markers on one face closer than the minimum separation is rejected. A
worsening move by Δ (in coverage, eq. 13) is accepted with the Metropolis probability exp(Δ/T).
Cooling follows Bertsimas & Tsitsiklis (1993): the logarithmic schedule T_t = T0·log 2 / log(t + 2)
of their convergence theorem, and the geometric schedule T_t = T0·α^t they describe as the one used
in practice. ``restarts`` independent runs (the paper: ten) are made, and the best layout is kept.

The objective is updated incrementally on the exact interval kernel (:mod:`markeropt.site.visibility`):
a move recounts only the poses whose seen intervals contain the marker's old or new position, found by
a stabbing query in the face's intervals sorted by their lower end (the state and the moves: :mod:`markeropt.solvers.sa_moves`).

References
----------
D. Bertsimas and J. Tsitsiklis, "Simulated Annealing", Statistical Science 8(1):10–15, 1993,
doi:10.1214/ss/1177011077.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np

from markeropt.errors import SolverError
from markeropt.parallel import check_executor, map_ordered
from markeropt.site.site import resident
from markeropt.solvers.outcome import SolveOutcome
from markeropt.solvers.sa_moves import Stabber, _initial, _Moves
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["SCHEDULES", "POSITIONS", "Stabber", "AnnealRun", "anneal", "simulated_annealing", "solve_sa", "temperature"]

SCHEDULES = ("geometric", "logarithmic")
POSITIONS = ("continuous", "slots")


def temperature(schedule: str, t: np.ndarray, T0: float, T_end: float, n: int) -> np.ndarray:
    """Temperature at iterations ``t`` of a run of ``n`` (Bertsimas & Tsitsiklis 1993, §2 and §4).

    ``"logarithmic"``: T_t = T0·log 2 / log(t + 2) — their theorem's d / log t, scaled so that T_0 = T0;
    it converges in probability to the global optimum for d large enough, but slowly.
    ``"geometric"``: T_t = T0·α^t with α = (T_end/T0)^(1/(n−1)), so that the last iteration is at T_end.
    """
    t = np.asarray(t, dtype=float)
    if schedule == "logarithmic":
        return T0 * math.log(2.0) / np.log(t + 2.0)
    alpha = (T_end / T0) ** (1.0 / max(1, n - 1))
    return T0 * alpha**t


@dataclass(frozen=True)
class AnnealRun:
    """One annealing run: the best layout it met and how it went."""

    face: np.ndarray  # (M,) face index of each marker
    offset: np.ndarray  # (M,) offset o_i = λ_i·W (m)
    covered_weight: float  # of the best layout, as the incremental objective counted it
    T0: float
    iterations: int  # iterations done (fewer than asked when the time limit struck)
    accepted: int
    infeasible: int  # proposals rejected for the minimum separation
    run: int  # index of the run among the restarts
    interrupted: bool = False  # Ctrl-C (or SIGTERM through the CLI) stopped it: the best met so far


def anneal(sc: "Scenario", M: int, rng: np.random.Generator, *, stab: Stabber, moves: _Moves, iterations: int,
           schedule: str, jump: float = 0.2, deadline: float = math.inf, run: int = 0) -> AnnealRun:
    """One annealing run of ``iterations`` Metropolis steps from a random layout (see module docs).

    ``stab`` answers which poses see a position, ``moves`` proposes positions; ``jump`` is the share of
    jumps among the moves; the run stops early after ``deadline`` (a ``time.perf_counter()`` value).
    """
    w = site_of(sc).poses.weight
    total = float(w.sum())
    face, offset = _initial(moves, M, rng)
    seen = [stab(int(f), float(o)) for f, o in zip(face, offset)]
    views = np.zeros(len(w), dtype=np.int64)
    for s in seen:
        views[s] += 1
    covered = float(w[views > 0].sum())

    def propose(u):
        i = int(u[0] * M) % M
        if u[1] < jump:
            f, o = moves.random_point(u[2], u[3])
        else:
            f, o = int(face[i]), moves.along(int(face[i]), float(offset[i]), float(u[4]))
        return i, f, o

    unit = bool(np.all(w == 1.0))  # unit weights: count instead of summing (same value, faster)

    def delta(i, new):
        """Covered weight gained by moving marker i to see ``new``; leaves views as if i were removed."""
        old = seen[i]
        views[old] -= 1
        lost, won = views[old] == 0, views[new] == 0  # poses only marker i saw; poses no other marker sees
        if unit:
            return float(np.count_nonzero(won) - np.count_nonzero(lost))
        return float(w[new][won].sum()) - float(w[old][lost].sum())

    # T0: a median worsening move of the random start is accepted with probability 1/2.
    probe = rng.random((200, 5))
    probe[:, 4] = rng.standard_normal(200)
    worse = []
    for u in probe:
        i, f, o = propose(u)
        if moves.feasible(face, offset, i, f, o):
            d = delta(i, stab(f, o))
            views[seen[i]] += 1  # undo
            if d < 0:
                worse.append(-d / total)
    w_min = float(w[w > 0].min()) / total if total > 0 else 1.0
    T0 = float(np.median(worse)) / math.log(2.0) if worse else w_min
    T_end = min(T0, w_min / 10.0)  # at the end a one-pose loss is accepted with probability e^−10
    T = temperature(schedule, np.arange(iterations), T0, T_end, iterations)

    best_face, best_offset, best = face.copy(), offset.copy(), covered
    try:
        t, accepted, infeasible, best, best_face, best_offset = _metropolis(
            iterations, 1024, rng, propose, moves, face, offset, stab, delta, views, seen, total, T, deadline, covered,
            best, best_face, best_offset)
    except _Stopped as stop:  # Ctrl-C: the best layout met so far is the run's result
        t, accepted, infeasible, best, best_face, best_offset = stop.state
        return AnnealRun(best_face, best_offset, best, T0, t, accepted, infeasible, run, interrupted=True)
    return AnnealRun(best_face, best_offset, best, T0, t, accepted, infeasible, run)


class _Stopped(Exception):
    """A KeyboardInterrupt inside the Metropolis loop, carrying the loop's state at that moment."""

    def __init__(self, state):
        self.state = state


def _metropolis(iterations, chunk, rng, propose, moves, face, offset, stab, delta, views, seen, total, T, deadline,
                covered, best, best_face, best_offset):
    """The Metropolis steps of :func:`anneal`, in chunks of ``chunk`` random draws: (iterations done,
    accepted, infeasible, best covered weight, its faces and offsets). On Ctrl-C the state so far is
    raised as :class:`_Stopped` (iterations counted by whole chunks)."""
    accepted = infeasible = 0
    t = 0
    try:
        while t < iterations:
            n = min(chunk, iterations - t)
            U = rng.random((n, 5))
            U[:, 4] = rng.standard_normal(n)
            A = np.log(rng.random(n))  # accept a worsening Δ when log u < Δ/T (Metropolis)
            for k in range(n):
                i, f, o = propose(U[k])
                if not moves.feasible(face, offset, i, f, o):
                    infeasible += 1
                    continue
                new = stab(f, o)
                d = delta(i, new)
                if d >= 0 or A[k] < d / (total * T[t + k]):
                    views[new] += 1
                    seen[i], face[i], offset[i] = new, f, o
                    covered += d
                    accepted += 1
                    if covered > best + 1e-12 * total:
                        best, best_face, best_offset = covered, face.copy(), offset.copy()
                else:
                    views[seen[i]] += 1
            t += n
            if time.perf_counter() > deadline:
                break
    except KeyboardInterrupt:
        raise _Stopped((t, accepted, infeasible, best, best_face, best_offset)) from None
    return t, accepted, infeasible, best, best_face, best_offset


def simulated_annealing(
    sc: "Scenario",
    M: int,
    *,
    restarts: int = 10,
    schedule: str = "geometric",
    iterations: int | None = None,
    positions: str = "continuous",
    step: float = 0.1,
    jump: float = 0.2,
    seed: int | None = None,
    time_limit: float | None = None,
    progress: Callable[[dict], None] | None = None,
    executor=None,
) -> tuple[AnnealRun, list[AnnealRun]]:
    """``restarts`` independent annealing runs; returns the best run and all runs.

    Parameters
    ----------
    restarts : independent runs, each from its own random layout (the paper: 10).
    schedule : "geometric" (practical, default) or "logarithmic" (the convergence theorem's).
    iterations : Metropolis steps per run; default 2000 + 500·M.
    positions : "continuous" (the paper's λ ∈ [ε, 1−ε]) or "slots" (only the MILP's slots).
    step : σ of an along-wall move as a share of the face's usable length.
    jump : probability that a move is a jump to a random point of any wall.
    seed : seeds the runs through ``numpy.random.SeedSequence(seed).spawn(restarts)``; None means 0,
        so that a repeated call returns the same layout.
    time_limit : seconds for all runs together; runs stop early when it strikes.
    progress : called after each run with {"restart", "covered_weight", "best", "time"}.
    executor : a :class:`concurrent.futures.Executor` (e.g. Dask's) running the restarts as tasks,
        each sent the scenario (its file content only) and its own seed: the same runs as serially. There,
        every run stops at the time limit counted from the call (runs are not cut short in order).

    Notes
    -----
    Cost O(restarts · iterations · (log n + w)) after the interval kernel, n the intervals of a face
    and w the stabbing window (at most n); memory O(K + n). No guarantee: the logarithmic schedule
    converges to a global optimum only as the number of steps grows without bound.
    """
    _check(restarts, "restarts", int, 1)
    iterations = default_iterations(M, iterations)
    _check(iterations, "iterations", int, 1)
    if schedule not in SCHEDULES:
        raise SolverError(f"`schedule` must be one of {', '.join(map(repr, SCHEDULES))}, not {schedule!r}", key="schedule")
    if positions not in POSITIONS:
        raise SolverError(f"`positions` must be one of {', '.join(map(repr, POSITIONS))}, not {positions!r}", key="positions")
    if not (isinstance(step, (int, float)) and step > 0):
        raise SolverError(f"`step` must be a number > 0, not {step!r}", key="step")
    if not (isinstance(jump, (int, float)) and 0 <= jump <= 1):
        raise SolverError(f"`jump` must be a probability in [0, 1], not {jump!r}", key="jump")
    t0 = time.perf_counter()
    deadline = math.inf if time_limit is None else t0 + float(time_limit)
    seq = np.random.SeedSequence(0 if seed is None else int(seed))
    children = seq.spawn(int(restarts))
    runs: list[AnnealRun] = []
    if check_executor(executor) is not None:
        wall_deadline = math.inf if time_limit is None else time.time() + float(time_limit)  # comparable across hosts
        tasks = [(sc, M, child, r, int(iterations), schedule, positions, float(step), float(jump), wall_deadline)
                 for r, child in enumerate(children)]
        try:
            for run in map_ordered(_anneal_task, tasks, executor):
                runs.append(run)
                if progress is not None:
                    progress({"restart": run.run, "covered_weight": run.covered_weight,
                              "best": max(x.covered_weight for x in runs), "time": time.perf_counter() - t0})
        except KeyboardInterrupt:
            if not runs:
                raise  # no run has finished: nothing to keep
            runs[-1] = dataclasses.replace(runs[-1], interrupted=True)  # the restarts still out are dropped
        return max(runs, key=lambda x: x.covered_weight), runs
    stab = Stabber(site_of(sc).visibility)
    moves = _Moves(sc, positions, float(step))
    for r, child in enumerate(children):
        run = anneal(sc, M, np.random.default_rng(child), stab=stab, moves=moves, iterations=int(iterations),
                     schedule=schedule, jump=float(jump), deadline=deadline, run=r)
        runs.append(run)
        if progress is not None:
            progress({"restart": r, "covered_weight": run.covered_weight,
                      "best": max(x.covered_weight for x in runs), "time": time.perf_counter() - t0})
        if run.interrupted or time.perf_counter() > deadline:
            break
    best = max(runs, key=lambda x: x.covered_weight)  # first of equals: deterministic
    return best, runs


def _anneal_task(sc, M, child, r, iterations, schedule, positions, step, jump, wall_deadline) -> AnnealRun:
    """One restart, as a task: the run ``simulated_annealing`` makes serially with seed ``child``."""
    sc = resident(sc)
    deadline = time.perf_counter() + (wall_deadline - time.time()) if math.isfinite(wall_deadline) else math.inf
    return anneal(sc, M, np.random.default_rng(child), stab=Stabber(site_of(sc).visibility), moves=_Moves(sc, positions, step),
                  iterations=iterations, schedule=schedule, jump=jump, deadline=deadline, run=r)


def default_iterations(M: int, iterations: int | None = None) -> int:
    """Metropolis steps per run: ``iterations``, or 2000 + 500·M when None."""
    return 2000 + 500 * int(M) if iterations is None else iterations


def _check(value, name: str, kind, minimum) -> None:
    if isinstance(value, bool) or not isinstance(value, (kind, np.integer)) or value < minimum:
        raise SolverError(f"`{name}` must be a whole number ≥ {minimum}, not {value!r}", key=name)


def solve_sa(sc: "Scenario", M: int, *, time_limit=None, seed=None, progress=None, restarts: int = 10,
             schedule: str = "geometric", iterations: int | None = None, positions: str = "continuous",
             step: float = 0.1, jump: float = 0.2, executor=None) -> SolveOutcome:
    """``solve_placement(..., method="sa")``: the best of ``restarts`` annealing runs.

    The outcome holds the best layout as (face, offset) arrays, sorted by face then offset, and its
    covered weight by the incremental count (``markeropt.placement.assemble`` re-evaluates it
    independently; the two must agree). ``bound`` is None and the status is "heuristic": annealing
    proves nothing.
    """
    t0 = time.perf_counter()
    best, runs = simulated_annealing(sc, M, restarts=restarts, schedule=schedule, iterations=iterations,
                                     positions=positions, step=step, jump=jump, seed=seed,
                                     time_limit=time_limit, progress=progress, executor=executor)
    order = np.lexsort((best.offset, best.face))
    done = sum(r.iterations for r in runs)
    stopped = done < restarts * default_iterations(M, iterations)
    interrupted = any(r.interrupted for r in runs)
    message = f"simulated annealing ({schedule}, {positions}): best of {len(runs)} runs"
    if interrupted:
        message += f"; interrupted after {done} iterations (the best layout met so far, no bound)"
    elif stopped:
        message += f"; the time limit stopped it after {done} iterations"
    return SolveOutcome(
        faces=np.asarray(best.face)[order].astype(np.int64),
        offsets=np.asarray(best.offset, dtype=float)[order],
        objective=float(best.covered_weight),
        bound=None,
        status="interrupted" if interrupted else "heuristic",
        message=message,
        runtime_s=time.perf_counter() - t0,
        info={
            "restarts": len(runs),
            "schedule": schedule,
            "positions": positions,
            "iterations": [r.iterations for r in runs],
            "run_covered_weight": [r.covered_weight for r in runs],
            "best_run": best.run,
            "T0": [r.T0 for r in runs],
            "accepted": [r.accepted for r in runs],
            "infeasible": [r.infeasible for r in runs],
            "seed": 0 if seed is None else int(seed),
            "time_limit_hit": stopped,
        },
    )
