"""nav.sim: the drive simulator -- code that makes data, kept apart from the navigation
that consumes it.  It is built from the physics of the spec (``shared/spec/formats.md``),
never from the filter's model: nothing here imports the navigation filter.

- :mod:`nav.sim.trajectory`: analytic vehicle trajectories (scenarios built from knots:
  ``paper``, ``paper-climb``, ``paper-flat``, ``hilly``, ``city``, ``loop``, ``short``) and
  a real car's body motion (:class:`~nav.sim.trajectory.BodyMotion`: slip in turns,
  suspension heave, pitch and roll vibration), all analytic.
- :mod:`nav.sim.imu`: exact IMU increments of a trajectory, and IMU error models:
  datasheet presets (turn-on biases drawn per seed) and fixed presets.
- :mod:`nav.sim.ldv`: the LDV on the vehicle: the spec's beam model with the true mount,
  lever arm, latency and frame averaging, Janus pair, white and coloured noise, dropouts.
- :mod:`nav.sim.drive`: whole drive files (IMU, LDV track(s), GNSS, truth) for ``ldv
  simulate drive``; :func:`~nav.sim.drive.simulate_drive` is the Python entry point, e.g.
  ``simulate_drive("paper-climb", imu="residual", vehicle="real", janus=True, seed=k)``.
- :mod:`nav.sim.raw`: raw photodetector captures of a drive (``--raw``); processing them
  is :mod:`nav.raw_ldv`'s job.
- ``_kernels``: compiled kernels (body-motion kinematics, sums of sinusoids), each checked
  against a plain NumPy twin.

Frames and units are those of :mod:`nav` (ENU navigation frame, RFU body frame, SI units).
"""
