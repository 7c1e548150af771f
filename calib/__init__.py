"""calib: the LDV's scale factor and mount angles, on the bench and on the road.

Follows the calibration life cycle: measured and reference data -> fit ->
coefficients with uncertainty -> apply -> residuals -> save and load (the
spec's calibration JSON, :mod:`ldvsig.ldv_params`).  Functions work on arrays;
the INS attitude that road calibration needs is passed in by :mod:`nav`.
"""
