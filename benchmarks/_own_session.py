"""Dask worker preload for the growth benchmark: put the worker in its own session.

Linux's scheduler autogroups processes by session and shares the CPU fairly between groups: workers
spawned by a LocalCluster sit in the caller's session and together get one group's share, so on a
machine shared with other jobs two such workers run no faster than one. A worker in its own session
competes like any other job, as a worker on its own host would.
"""
import os


def dask_setup(worker) -> None:  # noqa: ARG001 — the preload hook's signature
    try:
        os.setsid()
    except OSError:  # already a session or group leader: nothing to do
        pass
