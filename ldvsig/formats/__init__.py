"""Capture formats beyond HDF5, SigMF and .npy: one reader (and writer) module each.

:func:`ldvsig.capture.open_capture` dispatches here by format name
(``ldvsig.capture.FORMATS``: from the file suffix or ``--format``):

============  ==============================  =========================================
format        module                          files
============  ==============================  =========================================
``csv``       :mod:`ldvsig.formats.text`      oscilloscope / digitiser CSV and TSV exports
``wav``       :mod:`ldvsig.formats.wav`       WAV (PCM 8/16/32 bit, IEEE float)
``tdms``      :mod:`ldvsig.formats.tdms`      NI TDMS (optional extra ``nptdms``)
``bin``       :mod:`ldvsig.formats.rawbin`    raw binary samples (+ optional JSON sidecar)
============  ==============================  =========================================

Each module has ``open_reader(path, options) -> CaptureReader`` and a
``Sink(path, stack)`` used by :class:`ldvsig.capture.CaptureWriter`
(``start(dtype_name, meta)``, ``write(block)``, ``finish(n_samples)``; the
files are written under temporary names registered on ``stack`` and appear
only when the capture is complete).  Files the project writes carry the LDV
metadata in the file where the format allows (CSV header lines, a WAV
``ldvj`` chunk, TDMS properties) and in a JSON sidecar ``NAME.bin.json``
otherwise (raw binary).  Any unexpected parser exception on a malformed file
becomes one :class:`~ldvsig.errors.InputError` line (:func:`wrap_errors`).
"""

from __future__ import annotations

import importlib
import json
import math
import struct

from ..errors import InputError

__all__ = ["module", "sidecar_path", "read_sidecar", "write_json", "wrap_errors"]

_MODULES = {"csv": "text", "wav": "wav", "tdms": "tdms", "bin": "rawbin"}

def module(fmt):
    """The reader/writer module of format ``fmt`` (``"csv"``, ``"wav"``, ``"tdms"``, ``"bin"``)."""
    try:
        name = _MODULES[fmt]
    except KeyError:
        raise InputError("no reader for this format", field="--format", value=fmt) from None
    return importlib.import_module(f".{name}", __name__)


def sidecar_path(path, *, existing=False):
    """The JSON sidecar of ``NAME.ext``: ``NAME.ext.json`` (what the project writes).

    With ``existing=True``: ``NAME.ext.json`` if it exists, else ``NAME.json`` if
    that exists (a sidecar a user wrote), else ``NAME.ext.json``.
    """
    from pathlib import Path

    p = Path(path)
    own = p.with_name(p.name + ".json")
    if existing and not own.exists() and p.with_suffix(".json").exists():
        return p.with_suffix(".json")
    return own


def read_sidecar(path):
    """The JSON sidecar of ``path`` (:func:`sidecar_path`) as a dict, or {} if there is none."""
    p = sidecar_path(path, existing=True)
    if not p.exists():
        return {}
    try:
        with open(p, encoding="utf-8") as fp:
            meta = json.load(fp)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(f"not valid JSON ({' '.join(str(e).split())[:120]})", path=p) from None
    if not isinstance(meta, dict):
        raise InputError("expected a JSON object", path=p, value=type(meta).__name__)
    return meta


def write_json(tmp_path, meta):
    """Write ``meta`` as indented JSON (NaN and inf as null)."""
    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if hasattr(v, "item"):
            return clean(v.item())
        if hasattr(v, "tolist"):
            return v.tolist()
        return v

    with open(tmp_path, "w", encoding="utf-8") as fp:
        json.dump({k: clean(v) for k, v in meta.items()}, fp, indent=1)
        fp.write("\n")


def wrap_errors(path, what):
    """Context manager turning a parser's unexpected exception into one InputError line."""
    import contextlib

    @contextlib.contextmanager
    def _ctx():
        try:
            yield
        except InputError:
            raise
        except (ValueError, TypeError, LookupError, ArithmeticError, OSError, EOFError,
                AttributeError, RuntimeError, struct.error) as e:
            msg = " ".join(str(e).split())[:160] or type(e).__name__
            raise InputError(f"not a readable {what} ({msg})", path=path) from None

    return _ctx()
