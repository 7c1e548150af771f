"""nav.sim: the drive simulator -- code that makes data, kept apart from the navigation
that consumes it.

- :mod:`nav.sim.trajectory`: analytic vehicle trajectories (scenarios built from knots).
- :mod:`nav.sim.imu`: exact IMU increments from a trajectory, and datasheet IMU error models.
- :mod:`nav.sim.drive`: whole drive files (IMU, LDV track, GNSS, truth) for ``ldv simulate drive``.

Frames and units are those of :mod:`nav` (ENU navigation frame, RFU body frame, SI units).
"""
