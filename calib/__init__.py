"""calib: the LDV's scale factor and mount angles, on the bench and on the road.

Follows the calibration life cycle: measured and reference data -> fit ->
coefficients with uncertainty -> apply -> residuals -> save and load (the
spec's calibration JSON, :mod:`ldvsig.ldv_params`).  Functions work on arrays;
the INS attitude that road calibration needs is passed in by :mod:`nav`.

Modules
-------
bench
    :func:`~calib.bench.calibrate_bench` (time offset by cross-correlation, scale
    and frequency offset by robust IRLS, linearity per plateau, HAC covariance and
    block-bootstrap sigmas), :func:`~calib.bench.apply_calibration`,
    :func:`~calib.bench.bench_residuals`, :func:`~calib.bench.load_bench_session`.
road
    :func:`~calib.road.analytic_road_calibration` (trajectory similarity of LDV dead
    reckoning against a reference trajectory over segments), :func:`~calib.road.dead_reckon`;
    driven on drive files by :mod:`nav.road_calibration` (``ldv calibrate road``).
simulate
    Bench sessions with known truth (``ldv simulate bench``), as tracks or raw captures.
plot
    Reference/residual figures of a bench fit, road segment and convergence figures.
cli
    ``ldv calibrate bench`` and ``ldv simulate bench``.

Semantics of the result: ``scale_error`` e is relative to the nominal scale factor
k0 = wavelength / (2 cos theta) (the nominal LDV reads (1 + e) times the true speed,
k = k0 / (1 + e)); ``mount_yaw_deg`` / ``mount_pitch_deg`` are absolute angles of the
spec's mount model; ``frequency_offset_hz`` is removed before scaling, v = k (f_D - f_off).

Public API
----------
Importable from ``calib`` itself (loaded on first use): ``calibrate_bench`` (reference
speed + LDV track -> Calibration), ``calibrate_road`` (array level: LDV speeds + INS
attitude + reference positions -> RoadResult; the drive-level version, which runs the
INS itself, is :func:`nav.calibrate_road`), ``apply_calibration``, ``bench_residuals``,
``load_bench_session``, ``calibrate_bench_file``, ``simulate_bench``.
"""

_API = {
    "calibrate_bench": (".bench", "calibrate_bench"),
    "calibrate_bench_file": (".bench", "calibrate_bench_file"),
    "apply_calibration": (".bench", "apply_calibration"),
    "bench_residuals": (".bench", "bench_residuals"),
    "load_bench_session": (".bench", "load_bench_session"),
    "calibrate_road": (".road", "analytic_road_calibration"),
    "simulate_bench": (".simulate", "simulate_bench"),
}
__all__ = sorted(_API)


def __getattr__(name):
    if name in _API:
        import importlib

        mod, attr = _API[name]
        value = getattr(importlib.import_module(mod, __name__), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'calib' has no attribute {name!r}")
