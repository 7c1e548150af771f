"""Test-session settings: the FFTW wisdom cache of the tests is their own.

``ldv process`` times its FFT plans once per machine and keeps them in the user's cache
(:mod:`ldvsig.wisdom`); the tests (and the commands they run as child processes) use
``.test-cache/`` at the repository root instead, so they neither depend on nor write
into the user's cache, and a shape is still timed only once across runs.
"""

import os
from pathlib import Path

os.environ["XDG_CACHE_HOME"] = str(Path(__file__).resolve().parent.parent / ".test-cache")
