"""Stand-ins shared by the tests (not collected: no ``test_`` prefix)."""

import dataclasses

import numpy as np

from nav.error_model import BEAM20


@dataclasses.dataclass
class FakeFilter:
    """The parts of ``ErrorStateFilter`` a measurement object reads (angles rad, s)."""

    ldv_scale: float = 1e-3
    ldv_yaw: float = 0.01
    ldv_pitch: float = 0.02
    ldv_latency: float = 0.004
    veh_pitch: float = -0.01
    layout: object = BEAM20
    last_f: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((20, 20)))


def ensemble_info(fs=20e6, wavelength_m=1.55e-6, beam_angle_deg=80.0):
    """A stand-in CaptureInfo for ``plan_capture`` (1 s of samples, no shift)."""
    return type("EnsembleInfo", (), dict(
        path="<ensemble>", sample_rate_hz=fs, wavelength_m=wavelength_m,
        beam_angle_deg=beam_angle_deg, frequency_shift_hz=0.0, n_samples=int(fs),
        start_time_s=0.0, group=None))()


class ExpectedWelch:
    """The pipeline's Welch, returning a given expected PSD for every frame."""

    def __init__(self, welch, psd):
        self._welch, self._psd = welch, np.asarray(psd).reshape(-1)

    def __getattr__(self, name):
        return getattr(self._welch, name)

    def __call__(self, x):
        return np.repeat(self._psd[None, :], np.shape(x)[0], axis=0).astype(np.float32)
