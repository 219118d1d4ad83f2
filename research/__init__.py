"""Research: the consistency studies of the localisation filters and their prototypes (research/README.md).

Not part of the markeropt package: scripts run from the repository root as ``python -m research.<study>``.
"""
