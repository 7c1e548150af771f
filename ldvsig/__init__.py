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
"""

__version__ = "0.1.0"
