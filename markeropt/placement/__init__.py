"""Placement: the ``solve_placement`` front door, its methods, the :class:`Placement` result, sweeps."""
