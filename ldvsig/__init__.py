"""ldvsig: laser Doppler velocimeter signal processing.

From raw photodetector samples (ADC counts or volts) to a velocity track at a
fixed output rate (50 Hz by default).

Conventions
-----------
Units are SI throughout (s, Hz, m, m/s); names that carry another unit say so
(``_deg``, ``_db``, ``_hz``).  Samples lie on the last axis.  The LDV's beam
lies in its forward-down plane at ``beam_angle_deg`` = theta from the forward
axis, so a Doppler frequency ``f_D`` (Hz) gives the speed along that axis

    v = wavelength * f_D / (2 cos theta)                         [m/s]

(Ying et al., Chinese J. Lasers 44(12) 1204003, 2017, eq. 1).  Files at the
edges (captures, tracks) follow ``shared/spec/formats.md``.

Modules
-------
capture     read/write/stream captures (HDF5, SigMF, .npy + JSON sidecar)
simulate    faithful speckle capture simulator (truth beside the capture), front-end spurs
scatterers  an independent speckle model: point scatterers crossing a Gaussian spot
spurs       stationary narrow lines (spurs): found, masked out of the Doppler search
spectrum    Welch-averaged windowed real FFTs (pyfftw plans), noise floor
estimators  line estimators: spectral moments, Whittle ML, tone interpolators
tracking    sequential frequency tracking, M-of-N confirmation, validity reason codes
pipeline    capture -> frames -> track, streaming, in parallel
track       the velocity track dataclass and its file
ldv_params  the LDV's parameters and the calibration JSON
plot        spectrogram with track, velocity / SNR / width panels
api         the public entry point :func:`process` (arrays or files)


Public API
----------
The names below are importable from ``ldvsig`` itself (loaded on first use, so
``import ldvsig`` stays light):

process             samples (array) or capture file(s) -> velocity track
ProcessConfig       every pipeline setting, with the defaults ``ldv process`` uses
Track, load_track, save_track
open_capture, write_capture, list_captures
simulate_capture, write_simulated_capture
Calibration, load_calibration, save_calibration
InputError

Example
-------
>>> import ldvsig                                            # doctest: +SKIP
>>> cap, truth = ldvsig.simulate_capture(duration_s=0.2, sample_rate_hz=2e6,
...                                      speed_mps=3.0, beam_angle_deg=80.0)
>>> track = ldvsig.process(cap, fs=2e6, wavelength_m=1.55e-6, beam_angle_deg=80.0)
"""

__version__ = "0.1.0"

_API = {
    "process": ".api", "ProcessConfig": ".pipeline", "process_capture": ".pipeline",
    "Track": ".track", "load_track": ".track", "save_track": ".track",
    "open_capture": ".capture", "write_capture": ".capture", "list_captures": ".capture",
    "simulate_capture": ".simulate", "write_simulated_capture": ".simulate",
    "Calibration": ".ldv_params", "load_calibration": ".ldv_params",
    "save_calibration": ".ldv_params", "InputError": ".errors",
}
__all__ = sorted(_API)


def __getattr__(name):
    if name in _API:
        import importlib

        value = getattr(importlib.import_module(_API[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ldvsig' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_API))
