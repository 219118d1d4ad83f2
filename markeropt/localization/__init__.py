"""Localisation of the drone from the markers (paper §3.2, §4.2; docs/localization.md).

* :mod:`.models` — the constant-velocity and IMU process models and the pixel/bearing measurement
  of one marker (and the pixel's implicit equation), as CasADi functions with CasADi Jacobians;
* :mod:`.ekf` — :class:`ExtendedKalmanFilter` (filterpy's names, Joseph form, variable-size updates,
  the iterated and the second-order update as options);
* :mod:`.particle` — :class:`MarginalizedParticleFilter` (pose particles, a Kalman filter over the
  velocities each: a belief that is not Gaussian; ``FilterSettings(particles=N)``);
* :mod:`.imu` — the simulated IMU's readings and their preintegration into the IMU model's inputs;
* :mod:`.first_fix` — the first steps estimated by a batch Gauss–Newton (an option of the flights);
* :mod:`.trajectory` — ground truth sampled from a scenario's ``[[trajectory]]`` tables;
* :mod:`.simulate` — one Monte-Carlo flight with simulated measurements (docs/reference/visibility.md visibility);
* :mod:`.study` — the paper's comparison of a given layout with random and evenly spaced ones.
* :mod:`.twin` — the flights' linear-Gaussian twins: what share of steps a consistent filter keeps
  inside the χ² bands on the same flights (the calibrated consistency test).
"""
from markeropt.localization.ekf import ExtendedKalmanFilter
from markeropt.localization.imu import preintegrate, read_imu
from markeropt.localization.models import constant_velocity, imu_driven, marker_bearing, marker_pixel, marker_pixel_implicit, white_acceleration_Q
from markeropt.localization.particle import MarginalizedParticleFilter
from markeropt.localization.simulate import FilterSettings, Flight, fly, marker_set, visible_markers
from markeropt.localization.study import Study, consistency_bands, even_layout, random_layout, run_study
from markeropt.localization.trajectory import GroundTruth, acceleration_rms, sample_trajectory

__all__ = [
    "ExtendedKalmanFilter",
    "MarginalizedParticleFilter",
    "constant_velocity",
    "imu_driven",
    "marker_pixel",
    "marker_bearing",
    "marker_pixel_implicit",
    "white_acceleration_Q",
    "preintegrate",
    "read_imu",
    "FilterSettings",
    "Flight",
    "fly",
    "marker_set",
    "visible_markers",
    "Study",
    "run_study",
    "random_layout",
    "even_layout",
    "consistency_bands",
    "GroundTruth",
    "sample_trajectory",
    "acceleration_rms",
]
