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
