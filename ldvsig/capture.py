"""Capture input and output: raw photodetector samples, streamed in bounded memory.

Three on-disk forms of one capture (``shared/spec/formats.md``):

* **HDF5** -- ``/capture/adc`` (N,) int16 or float32, chunked, with the group
  attributes ``sample_rate_hz``, ``start_time_s``, ``wavelength_m``,
  ``beam_angle_deg`` and optionally ``volts_per_count`` and
  ``frequency_shift_hz`` (the acousto-optic shift, an extension of the spec).  A drive or bench file
  holds captures as ``/ldv/captures/<name>`` groups laid out the same way
  (HDF5 external links to capture files are followed).
* **SigMF** -- ``NAME.sigmf-meta`` + ``NAME.sigmf-data`` (real ``ri16_le`` or
  ``rf32_le``; ``core:sample_rate``; the LDV attributes under the ``ldv:``
  extension namespace: ``ldv:wavelength_m``, ``ldv:beam_angle_deg``,
  ``ldv:start_time_s``, ``ldv:volts_per_count``, ``ldv:frequency_shift_hz``,
  and ``ldv:n_samples``, checked on read to catch a truncated data file).  The
  data file is memory mapped and read in chunks.
* **NumPy** -- ``NAME.npy`` (memory mapped) + ``NAME.json`` holding the same
  attributes as the HDF5 group.

Further formats, each a reader (and writer) module of :mod:`ldvsig.formats`
behind the one dispatch :func:`open_capture` (by file suffix or ``format=``):
oscilloscope / digitiser CSV and TSV exports (:mod:`ldvsig.formats.text`), WAV
(:mod:`ldvsig.formats.wav`), NI TDMS (:mod:`ldvsig.formats.tdms`, needs the
``nptdms`` extra) and raw binary (:mod:`ldvsig.formats.rawbin`).  Metadata a
file does not state (or states wrongly) comes from :class:`CaptureOptions`
(the ``ldv process`` flags ``--sample-rate``, ``--wavelength``, ...); a missing
required field is an :class:`~ldvsig.errors.InputError` naming the file, the
field and the flag that supplies it.

Sample types: int8, uint8, int16, uint16, int32, float32, float64 (real
detection), and quadrature (I/Q) detection as complex64 / complex128 or
interleaved pairs ``(N, 2)`` of int8/int16/int32/float32/float64 (named
``ci8``, ``ci16``, ``ci32``, ``cf32``, ``cf64``, as SigMF's datatypes).  I/Q
captures (:attr:`CaptureInfo.iq`) carry the sign of the Doppler shift.

Readers return float32 volts (``counts * volts_per_count``; plain counts when
the capture states no scale), complex64 for I/Q captures.  Every problem with a file is an
:class:`~ldvsig.errors.InputError` naming the file, the field and the value;
non-finite samples are detected while streaming and reported with their index.
Writers are atomic (:func:`ldvsig.atomic.atomic_path`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import struct
import threading
import types
import warnings
from pathlib import Path

import h5py
import numpy as np

from .atomic import atomic_path
from .errors import InputError
from .hdf5 import open_h5_read

__all__ = ["CaptureInfo", "CaptureOptions", "CaptureReader", "CaptureWriter", "open_capture",
           "list_captures", "write_capture", "write_capture_group", "link_capture",
           "check_capture_sequence", "capture_format", "SIGMF_EXTENSION", "FORMATS",
           "METADATA_FLAGS", "SAMPLE_TYPES"]

#: The SigMF extension declaration written into ``core:extensions``.
SIGMF_EXTENSION = types.MappingProxyType({"name": "ldv", "version": "1.0.0", "optional": True})

_ATTRS = ("sample_rate_hz", "start_time_s", "wavelength_m", "beam_angle_deg")


def _sigmf_dtypes():
    """SigMF ``core:datatype`` -> NumPy dtype (complex integer pairs as (2,) subarrays)."""
    out = {}
    for name, base in (("i8", "i1"), ("u8", "u1"), ("i16", "i2"), ("u16", "u2"),
                       ("i32", "i4"), ("f32", "f4"), ("f64", "f8")):
        ends = (("", "|"),) if name.endswith("8") and not name.startswith("f") else \
            (("_le", "<"), ("_be", ">"))
        for suf, bo in ends:
            out[f"r{name}{suf}"] = np.dtype(bo + base)
            if name[0] == "u":
                continue
            if name[0] == "f":
                out[f"c{name}{suf}"] = np.dtype(bo + ("c8" if name == "f32" else "c16"))
            else:
                out[f"c{name}{suf}"] = np.dtype((bo + base, (2,)))
    return out


_SIGMF_DTYPES = _sigmf_dtypes()
_SIGMF_SUFFIXES = (".sigmf-meta", ".sigmf-data")

#: Sample type names of :attr:`CaptureInfo.dtype`: real, complex, and I/Q pairs.
SAMPLE_TYPES = ("int8", "uint8", "int16", "uint16", "int32", "float32", "float64",
                "complex64", "complex128", "ci8", "ci16", "ci32", "cf32", "cf64")
_PAIR_BASE = {"ci8": "int8", "ci16": "int16", "ci32": "int32", "cf32": "float32",
              "cf64": "float64"}

#: Capture formats and the file suffixes that imply them (``format=`` / ``--format``).
FORMATS = types.MappingProxyType({
    "hdf5": (".h5", ".hdf5", ".hdf", ".he5"), "sigmf": _SIGMF_SUFFIXES, "npy": (".npy",),
    "csv": (".csv", ".tsv", ".txt"), "wav": (".wav",), "tdms": (".tdms",),
    "bin": (".bin", ".raw", ".dat"),
})
_FORMAT_ALIASES = {"h5": "hdf5", "tsv": "csv", "raw": "bin"}

# what a read that fails inside a damaged file raises (InputError, a ValueError, is caught
# before these, so a reader's own one-line errors pass through unchanged)
_READ_ERRORS = (OSError, ValueError, LookupError, ArithmeticError, EOFError, TypeError,
                RuntimeError, struct.error)

#: Metadata fields and the command-line flag (with unit) that supplies or overrides each.
METADATA_FLAGS = types.MappingProxyType({
    "sample_rate_hz": "--sample-rate (Hz)", "start_time_s": "--start-time (s)",
    "wavelength_m": "--wavelength (m)", "beam_angle_deg": "--beam-angle (deg)",
    "frequency_shift_hz": "--frequency-shift (Hz)", "volts_per_count": "--volts-per-count (V)",
})


@dataclasses.dataclass(frozen=True)
class CaptureOptions:
    """How to read a capture: metadata supplied or overridden by the user, and file layout.

    Every field is optional (None: what the file states).  A metadata value
    given here takes precedence over the file's.

    Attributes
    ----------
    format : str or None
        ``"hdf5"``, ``"sigmf"``, ``"npy"``, ``"csv"``, ``"wav"``, ``"tdms"`` or
        ``"bin"`` (None: from the suffix, :func:`capture_format`).
    sample_rate_hz : float or None
        ADC sample rate, Hz.
    start_time_s : float or None
        Time of sample 0 in the drive's time base, s.
    wavelength_m : float or None
        Laser wavelength in air, m.
    beam_angle_deg : float or None
        Beam angle theta to the direction of motion, deg.
    frequency_shift_hz : float or None
        Acousto-optic frequency shift, Hz.
    volts_per_count : float or None
        ADC scale, V per count.
    dtype : str or None
        Sample type of a raw binary file (:data:`SAMPLE_TYPES`, or NumPy spellings
        such as ``"<i2"``).
    byte_order : {"little", "big"} or None
        Byte order of a raw binary file (default little).
    offset_bytes : int or None
        Header bytes before the first sample of a raw binary file (default 0).
    channel : str or None
        Signal to read from a multi-channel file: a column name of a CSV, a
        channel name (``"group/channel"`` or ``"channel"``) of a TDMS file, or
        a 1-based signal number (``"2"``: the second signal column/channel).
    iq : bool
        Read two signals as in-phase and quadrature (I, Q) parts (CSV columns,
        WAV or TDMS channels: the selected one and the next).
    """

    format: str | None = None
    sample_rate_hz: float | None = None
    start_time_s: float | None = None
    wavelength_m: float | None = None
    beam_angle_deg: float | None = None
    frequency_shift_hz: float | None = None
    volts_per_count: float | None = None
    dtype: str | None = None
    byte_order: str | None = None
    offset_bytes: int | None = None
    channel: str | None = None
    iq: bool = False

    def __post_init__(self):
        if self.format is not None:
            fmt = _FORMAT_ALIASES.get(str(self.format).lower(), str(self.format).lower())
            if fmt not in FORMATS:
                raise InputError(f"unknown capture format (one of {', '.join(FORMATS)})",
                                 field="--format", value=self.format)
            object.__setattr__(self, "format", fmt)
        if self.byte_order not in (None, "little", "big"):
            raise InputError("byte order must be little or big", field="--byte-order",
                             value=self.byte_order)
        if self.offset_bytes is not None and (isinstance(self.offset_bytes, bool) or
                                              int(self.offset_bytes) != self.offset_bytes or
                                              self.offset_bytes < 0):
            raise InputError("offset must be a whole number of bytes >= 0", field="--offset",
                             value=self.offset_bytes)
        for k in METADATA_FLAGS:
            v = getattr(self, k)
            if v is not None:
                _number(v, path=None, field=METADATA_FLAGS[k].split()[0])

    def metadata(self):
        """The metadata fields given (name -> value)."""
        return {k: getattr(self, k) for k in METADATA_FLAGS if getattr(self, k) is not None}

_H5_CHUNK = 1 << 18  # samples per HDF5 chunk (512 KiB of int16)


# --- description -----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class CaptureInfo:
    """What a capture holds (no samples).

    Attributes
    ----------
    path : str
        The file holding the samples (for SigMF the ``.sigmf-meta`` file; for
        an HDF5 external link the linked file).
    group : str or None
        HDF5 group of the capture (``"/capture"`` or ``"/ldv/captures/<name>"``);
        None for SigMF and .npy.
    format : str
        ``"hdf5"``, ``"sigmf"`` or ``"npy"``.
    n_samples : int
        Number of samples.
    sample_rate_hz : float
        ADC sample rate, Hz.
    start_time_s : float
        Time of sample 0 in the drive's time base, s.
    wavelength_m : float
        Laser wavelength in air, m.
    beam_angle_deg : float
        Beam angle theta to the direction of motion, deg.
    volts_per_count : float or None
        ADC scale, V per count; None if not stated (samples are then read as is).
    dtype : str
        Stored sample type (:data:`SAMPLE_TYPES`): e.g. ``"int16"``, ``"float32"``,
        ``"complex64"`` or ``"ci16"`` (int16 I/Q pairs).
    frequency_shift_hz : float
        Acousto-optic frequency shift of the LDV (the line of zero speed), Hz;
        0.0 when the capture does not state one (optional attribute
        ``frequency_shift_hz``, an extension of ``formats.md``).
    """

    path: str
    group: str | None
    format: str
    n_samples: int
    sample_rate_hz: float
    start_time_s: float
    wavelength_m: float
    beam_angle_deg: float
    volts_per_count: float | None
    dtype: str
    frequency_shift_hz: float = 0.0

    @property
    def iq(self) -> bool:
        """True for quadrature (I/Q) samples: complex, the Doppler frequency is signed."""
        return self.dtype.startswith("c")

    @property
    def duration_s(self) -> float:
        """Length of the capture, s (``n_samples / sample_rate_hz``)."""
        return self.n_samples / self.sample_rate_hz

    @property
    def end_time_s(self) -> float:
        """Time just after the last sample, s (``start_time_s + duration_s``)."""
        return self.start_time_s + self.duration_s


def capture_format(path, format=None) -> str:
    """The capture format of a file: ``format`` if given, else implied by its name.

    Suffixes (:data:`FORMATS`): ``.sigmf-meta`` / ``.sigmf-data`` -> SigMF, ``.npy``
    -> NumPy (+ optional JSON sidecar), ``.csv`` / ``.tsv`` / ``.txt`` -> CSV,
    ``.wav`` -> WAV, ``.tdms`` -> TDMS, ``.bin`` / ``.raw`` / ``.dat`` -> raw
    binary; anything else -> HDF5.
    """
    if format is not None:
        fmt = _FORMAT_ALIASES.get(str(format).lower(), str(format).lower())
        if fmt not in FORMATS:
            raise InputError(f"unknown capture format (one of {', '.join(FORMATS)})",
                             path=path, field="--format", value=format)
        return fmt
    name = str(path).lower()
    for fmt, sufs in FORMATS.items():
        if name.endswith(sufs):
            return fmt
    return "hdf5"


def _sigmf_base(path) -> Path:
    p = Path(path)
    for suf in _SIGMF_SUFFIXES + (".sigmf",):
        if p.name.lower().endswith(suf):
            return p.with_name(p.name[: -len(suf)])
    return p


def _npy_paths(path):
    p = Path(path)
    if p.suffix.lower() == ".npy":
        return p, p.with_suffix(".json")
    return p.with_name(p.name + ".npy"), p.with_name(p.name + ".json")


# --- attribute validation ----------------------------------------------------------------------
def _number(value, *, path, field, positive=False, optional=False, key=None):
    """A finite real scalar from an attribute, else InputError.

    ``key`` (a :data:`METADATA_FLAGS` name) makes the message of a missing value
    name the flag that supplies it.
    """
    if value is None:
        if optional:
            return None
        hint = f"; give it with {METADATA_FLAGS[key]}" if key in METADATA_FLAGS else ""
        raise InputError(f"missing attribute{hint}", path=path, field=field)
    if isinstance(value, bytes | str) or isinstance(value, bool | np.bool_):
        raise InputError("attribute must be a number", path=path, field=field, value=value)
    arr = np.asarray(value)
    if arr.size != 1 or arr.dtype.kind not in "iuf":
        raise InputError("attribute must be a real scalar", path=path, field=field, value=value)
    x = float(arr.reshape(()))
    if not math.isfinite(x):
        raise InputError("attribute must be finite", path=path, field=field, value=x)
    if positive and x <= 0:
        raise InputError("attribute must be positive", path=path, field=field, value=x)
    return x


def _check_attrs(get, *, path, prefix, field_of=None):
    """Validate the LDV attributes; ``get(name)`` returns the raw value or None.

    ``field_of(name)`` names the field in messages (default ``prefix + name``).
    """
    def fld(k):
        return field_of(k) if field_of is not None else f"{prefix}{k}"

    fs = _number(get("sample_rate_hz"), path=path, field=fld("sample_rate_hz"), positive=True,
                 key="sample_rate_hz")
    t0 = _number(get("start_time_s"), path=path, field=fld("start_time_s"), key="start_time_s")
    wl = _number(get("wavelength_m"), path=path, field=fld("wavelength_m"), positive=True,
                 key="wavelength_m")
    if not 1e-7 <= wl <= 1e-4:
        raise InputError("wavelength must be in metres (1e-7..1e-4)", path=path,
                         field=fld("wavelength_m"), value=wl)
    th = _number(get("beam_angle_deg"), path=path, field=fld("beam_angle_deg"),
                 key="beam_angle_deg")
    if not 0.0 <= th < 90.0:
        raise InputError("beam angle must be in [0, 90) deg", path=path,
                         field=fld("beam_angle_deg"), value=th)
    vpc = _number(get("volts_per_count"), path=path, field=fld("volts_per_count"),
                  positive=True, optional=True)
    return fs, t0, wl, th, vpc


def resolve_metadata(get, options=None, *, path, field_of, iq=False):
    """Validated metadata of a capture: the user's :class:`CaptureOptions` over the file's.

    Parameters
    ----------
    get : callable
        ``get(name)`` -> the value the file states for a :data:`METADATA_FLAGS`
        name, or None.
    options : CaptureOptions, optional
        Values given by the user (take precedence).
    path : str or os.PathLike
        The file (for messages).
    field_of : callable
        ``field_of(name)`` -> how the file names the field (for messages).
    iq : bool
        I/Q samples (the frequency shift may then be negative).

    Returns
    -------
    dict
        ``sample_rate_hz``, ``start_time_s``, ``wavelength_m``, ``beam_angle_deg``
        (floats), ``volts_per_count`` (float or None), ``frequency_shift_hz`` (float).

    Raises
    ------
    InputError
        A missing required field (the message names the file, the field and the
        flag that supplies it) or an invalid value.
    """
    given = options.metadata() if options is not None else {}

    def pick(k):
        return given[k] if k in given else get(k)

    def fld(k):
        return METADATA_FLAGS[k].split()[0] if k in given else field_of(k)

    fs, t0, wl, th, vpc = _check_attrs(pick, path=path, prefix="", field_of=fld)
    shift = _check_shift(pick("frequency_shift_hz"), fs, path=path,
                         field=fld("frequency_shift_hz"), iq=iq)
    return {"sample_rate_hz": fs, "start_time_s": t0, "wavelength_m": wl,
            "beam_angle_deg": th, "volts_per_count": vpc, "frequency_shift_hz": shift}


def _check_shift(value, fs, *, path, field, iq=False):
    """The optional frequency shift attribute, Hz: 0.0 if absent, else in [0, fs/2)."""
    shift = _number(value, path=path, field=field, optional=True)
    if shift is None:
        return 0.0
    if not (0.0 <= shift < fs / 2 or (iq and abs(shift) < fs / 2)):
        raise InputError(f"frequency shift must be in [0, fs/2 = {fs / 2:g}) Hz", path=path,
                         field=field, value=shift)
    return shift


_REAL = {("i", 1): "int8", ("u", 1): "uint8", ("i", 2): "int16", ("u", 2): "uint16",
         ("i", 4): "int32", ("f", 4): "float32", ("f", 8): "float64"}
_PAIRS = {("i", 1): "ci8", ("i", 2): "ci16", ("i", 4): "ci32", ("f", 4): "cf32",
          ("f", 8): "cf64"}


def sample_type(dt, shape, *, path, field):
    """The :data:`SAMPLE_TYPES` name of stored samples of NumPy ``dt`` and ``shape``.

    1-D real (int8/uint8/int16/uint16/int32/float32/float64) or complex
    (complex64/complex128) samples, or ``(N, 2)`` I/Q pairs of int8/16/32 or
    float32/64; anything else is an InputError.
    """
    dt = np.dtype(dt)
    shape = tuple(shape)
    if dt.subdtype is not None:
        dt, sub = dt.subdtype
        shape = shape + tuple(sub)
    key = (dt.kind, dt.itemsize)
    if len(shape) == 1:
        if key in _REAL:
            return _REAL[key]
        if key in (("c", 8), ("c", 16)):
            return "complex64" if dt.itemsize == 8 else "complex128"
    elif len(shape) == 2 and shape[1] == 2 and key in _PAIRS:
        return _PAIRS[key]
    raise InputError("unsupported samples (expected (N,) int8/int16/int32/float32/float64/"
                     "complex or (N, 2) I/Q pairs)", path=path, field=field,
                     value=f"{dt} {shape}")


def _check_dtype(dt, *, path, field):
    """The :data:`SAMPLE_TYPES` name of a 1-D dtype or a type name (writers)."""
    if isinstance(dt, str) and dt in _PAIR_BASE:
        return dt
    return sample_type(dt, (1,), path=path, field=field)


def storage_dtype(name):
    """NumPy dtype of one stored sample of a :data:`SAMPLE_TYPES` name (pairs: (2,) subarray)."""
    if name in _PAIR_BASE:
        return np.dtype((np.dtype(_PAIR_BASE[name]), (2,)))
    return np.dtype(name)


# --- reader ------------------------------------------------------------------------------------
class CaptureReader:
    """An open capture: random access and chunked streaming in bounded memory.

    Use :func:`open_capture` to make one; it is a context manager (``close()``
    releases the file).

    Attributes
    ----------
    info : CaptureInfo
        Description of the capture.
    """

    def __init__(self, info, source, closer):
        self.info = info
        self._src = source          # object with __getitem__(slice) -> native array
        self._closer = closer
        self._scale = None if info.volts_per_count is None else np.float32(info.volts_per_count)
        self._pairs = info.dtype in _PAIR_BASE
        self._is_float = info.dtype.startswith(("float", "complex", "cf"))
        self._h5_direct = None      # _H5Direct of an HDF5 source (False: not possible)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        """Release the file (idempotent)."""
        if self._h5_direct:
            self._h5_direct.close()
        self._h5_direct = None
        if self._closer is not None:
            self._closer()
            self._closer = None
            self._src = None

    def __len__(self):
        return self.info.n_samples

    def _field(self):
        i = self.info
        if i.format == "hdf5":
            return f"{i.group.rstrip('/')}/adc"
        return getattr(self._src, "field", "samples")

    def read_raw(self, start, count, *, check_finite=True, out=None):
        """Samples ``start .. start+count-1`` in their stored type.

        Real samples come as stored (int16, float32, ...); I/Q pairs of ``ci8``,
        ``ci16``, ``cf32`` as complex64 (``ci32``, ``cf64`` as complex128: exact),
        complex samples as stored.

        Parameters
        ----------
        start, count : int
            First sample index and number of samples; must lie inside the capture.
        check_finite : bool
            Raise on NaN or infinite float samples (False: return them; the signal
            pipeline marks such frames invalid instead).
        out : ndarray, shape (count,), optional
            A buffer the samples may be read into (C-contiguous, of the type
            returned, see :meth:`raw_dtype`), so a stream of chunks needs no fresh
            memory (and page faults) per chunk.  Used where the source can fill it
            directly (HDF5 datasets, raw and ``.npy`` files of real samples); the
            result is then ``out`` itself, else a new array as without it.

        Returns
        -------
        ndarray, shape (count,)
        """
        start, count = int(start), int(count)
        n = self.info.n_samples
        if start < 0 or count < 0 or start + count > n:
            raise ValueError(f"read({start}, {count}) outside the capture's {n} samples")
        if self._src is None:
            raise ValueError("capture is closed")
        if out is not None and not self._pairs and self._read_into(start, count, out):
            if self._is_float and check_finite:
                self._check_finite(out, start)
            return out
        try:
            raw = np.asarray(self._src[start:start + count])
        except InputError:
            raise
        except _READ_ERRORS as e:
            raise self._corrupt(start, count, e) from None
        if raw.dtype.byteorder not in "=|":
            raw = raw.astype(raw.dtype.newbyteorder("="))
        if self._pairs:
            if raw.shape != (count, 2):
                raise InputError(f"expected ({count}, 2) I/Q pairs", path=self.info.path,
                                 field=self._field(), value=raw.shape)
            out = np.empty(count, np.complex128 if self.info.dtype in ("cf64", "ci32")
                           else np.complex64)
            out.real = raw[:, 0]
            out.imag = raw[:, 1]
            raw = out
        if self._is_float and check_finite:
            self._check_finite(raw, start)
        return raw

    def raw_dtype(self):
        """NumPy dtype of :meth:`read_raw`'s samples (native byte order)."""
        if self._pairs:
            return np.dtype(np.complex128 if self.info.dtype in ("cf64", "ci32")
                            else np.complex64)
        return np.dtype(self.info.dtype)

    def _read_into(self, start, count, out):
        """Fill ``out`` with samples ``start:start+count`` straight from the source, if it
        can (an HDF5 dataset or a raw-file map of the same native type); True if done."""
        src = self._src
        if (out.shape != (count,) or not out.flags.c_contiguous or not out.flags.writeable
                or count == 0):
            return False
        try:
            if isinstance(src, h5py.Dataset):
                if src.dtype != out.dtype or not src.dtype.isnative or src.ndim != 1:
                    return False
                direct = self._h5_direct
                if direct is None:
                    with _H5_DIRECT_LOCK:  # (threads share a reader: one file descriptor)
                        if self._h5_direct is None:
                            self._h5_direct = _H5Direct.of(src)
                        direct = self._h5_direct
                if not (direct and direct.read_into(start, out)):
                    src.read_direct(out, np.s_[start:start + count])
                return True
            if isinstance(src, _ChunkMap):
                return src.read_into(start, out)
        except InputError:
            raise
        except _READ_ERRORS as e:
            raise self._corrupt(start, count, e) from None
        return False

    def _corrupt(self, start, count, e):
        """The one-line error of a read that failed inside the file."""
        return InputError(f"cannot read samples {start}..{start + count} (truncated or "
                          f"corrupt file: {e})", path=self.info.path, field=self._field())

    def _check_finite(self, raw, start):
        if not np.isfinite(raw).all():
            k = int(np.flatnonzero(~np.isfinite(raw))[0])
            raise InputError(f"non-finite sample at index {start + k}", path=self.info.path,
                             field=self._field(), value=complex(raw[k]) if raw.dtype.kind == "c"
                             else float(raw[k]))

    def read(self, start, count, *, out=None):
        """Samples ``start .. start+count-1`` as float32 volts (complex64 for I/Q).

        Parameters
        ----------
        start, count : int
            First sample index and number of samples; must lie inside the capture.
        out : ndarray of float32, shape (count,), optional
            Buffer to fill (avoids an allocation per chunk).

        Returns
        -------
        ndarray of float32, shape (count,)
            ``counts * volts_per_count`` (V), or the stored values if the capture
            states no scale.

        Raises
        ------
        InputError
            If the file cannot be read there or a sample is NaN/inf (the message
            gives the sample index).
        """
        raw = self.read_raw(start, count)
        want = np.complex64 if self.info.iq else np.float32
        if out is not None:
            if out.shape != (int(count),) or out.dtype != want:
                raise ValueError(f"out must be {np.dtype(want)} of shape ({count},), got "
                                 f"{out.dtype} {out.shape}")
            if self._scale is not None:
                np.multiply(raw, self._scale, out=out, casting="unsafe")
            else:
                out[...] = raw
            return out
        res = raw.astype(want, copy=not raw.flags.writeable or raw.base is not None)
        if self._scale is not None:
            res *= self._scale
        return res

    def iter_chunks(self, chunk_samples, *, overlap=0, start=0, stop=None, progress=False):
        """Stream the capture in chunks of float32 volts.

        Chunk ``k`` begins at ``start + k * (chunk_samples - overlap)`` and holds
        ``chunk_samples`` samples (the last one may be shorter), so consecutive
        chunks share ``overlap`` samples.  Memory stays bounded by one chunk.

        Parameters
        ----------
        chunk_samples : int
            Samples per chunk (> overlap).
        overlap : int, optional
            Samples shared by consecutive chunks (default 0).
        start, stop : int, optional
            Sample range to stream (default: the whole capture).
        progress : bool, optional
            Show a progress bar (samples).

        Yields
        ------
        (int, ndarray of float32)
            Index of the chunk's first sample and its samples (V).
        """
        chunk_samples, overlap = int(chunk_samples), int(overlap)
        if chunk_samples <= 0 or not 0 <= overlap < chunk_samples:
            raise ValueError(f"need chunk_samples > overlap >= 0 (got {chunk_samples}, "
                             f"{overlap})")
        n = self.info.n_samples
        stop = n if stop is None else min(int(stop), n)
        step = chunk_samples - overlap
        i = int(start)
        from .progress import progress_bar

        with progress_bar(total=max(stop - i, 0), desc=Path(self.info.path).name, unit="S",
                          unit_scale=True, enabled=progress) as bar:
            while i < stop:
                m = min(chunk_samples, stop - i)
                yield i, self.read(i, m)
                bar.update(min(step, m) if i + m < stop else m)
                if i + m >= stop:
                    break
                i += step


# --- opening ---------------------------------------------------------------------------------
def open_capture(path, *, group="/capture", options=None) -> CaptureReader:
    """Open a capture for reading, validating it.

    Parameters
    ----------
    path : str or os.PathLike
        HDF5 capture/drive/bench file, ``NAME.sigmf-meta`` (or ``.sigmf-data``),
        ``NAME.npy`` (``NAME.json`` beside it optional), a CSV/TSV scope export,
        a WAV, a TDMS or a raw binary file (see :data:`FORMATS`).
    group : str, optional
        HDF5 group of the capture: ``"/capture"`` (default) or a drive file's
        ``"/ldv/captures/<name>"`` (external links are followed).  Ignored for
        other formats.
    options : CaptureOptions, optional
        Format (else from the suffix), metadata that supplies or overrides the
        file's, and the layout of files that do not describe themselves.

    Returns
    -------
    CaptureReader
        Context manager with ``.info``, ``.read``, ``.iter_chunks``.

    Raises
    ------
    InputError
        Missing file, not HDF5 / truncated / corrupt, missing group or dataset,
        missing or invalid attributes, wrong sample type or shape, no samples.
    """
    options = CaptureOptions() if options is None else options
    fmt = capture_format(path, options.format)
    if fmt in _OPENERS:
        return _OPENERS[fmt](path, group, options)
    from . import formats

    return formats.module(fmt).open_reader(path, options)


def _resolve_group(f, path, group):
    """Follow ``group`` (and external links on the way); return (group, file, path, opened)."""
    opened = []
    here, here_path, cur = f, Path(path), "/"
    try:
        for name in [p for p in str(group).split("/") if p]:
            parent = here[cur]
            if not isinstance(parent, h5py.Group):
                raise InputError("expected a group", path=here_path, field=cur)
            child = cur.rstrip("/") + "/" + name
            link = parent.get(name, getlink=True)
            if link is None:
                raise InputError("missing group", path=here_path, field=child)
            if isinstance(link, h5py.ExternalLink):
                target = Path(link.filename)
                cands = [target] if target.is_absolute() else [here_path.parent / target, target]
                found = next((c for c in cands if c.exists()), None)
                if found is None:
                    raise InputError("external link to a missing file", path=here_path,
                                     field=child, value=str(link.filename))
                ext = open_h5_read(found)
                opened.append(ext)
                here, here_path = ext, found
                cur = link.path if link.path.startswith("/") else "/" + link.path
                if cur not in here:
                    raise InputError("external link target missing", path=found, field=cur)
            else:
                cur = child
        try:
            obj = here[cur]
        except (KeyError, OSError) as e:
            raise InputError(f"cannot open ({e})", path=here_path, field=cur) from None
        if not isinstance(obj, h5py.Group):
            raise InputError("expected a group", path=here_path, field=cur)
    except BaseException:
        for o in opened:
            o.close()
        raise
    return obj, here_path, cur, opened


def _h5_info(f, path, group, options=None):
    """Validate the capture group ``group``; return (info, dataset, extra files opened)."""
    g, real_path, real_group, opened = _resolve_group(f, path, group)
    try:
        field = real_group.rstrip("/") + "/adc"
        if "adc" not in g:
            raise InputError("missing dataset", path=real_path, field=field)
        try:
            ds = g["adc"]
        except (KeyError, OSError) as e:
            raise InputError(f"cannot open dataset ({e})", path=real_path, field=field) from None
        if not isinstance(ds, h5py.Dataset):
            raise InputError("expected a dataset", path=real_path, field=field)
        dtype = sample_type(ds.dtype, ds.shape, path=real_path, field=field)
        if ds.shape[0] == 0:
            raise InputError("empty capture (0 samples)", path=real_path, field=field)
        attrs = g.attrs
        prefix = real_group.rstrip("/") + "@"
        meta = resolve_metadata(lambda k: attrs.get(k), options, path=real_path,
                                field_of=lambda k: f"{prefix}{k}", iq=dtype.startswith("c"))
    except BaseException:
        for o in opened:
            o.close()
        raise
    info = CaptureInfo(path=str(real_path), group=real_group, format="hdf5",
                       n_samples=int(ds.shape[0]), dtype=dtype, **meta)
    return info, ds, opened


def _open_hdf5(path, group, options=None):
    from .formats import wrap_errors

    _not_hdf5_hint(path)
    f = open_h5_read(path)
    try:
        with wrap_errors(path, f"HDF5 capture (corrupt group {group}?)"):
            info, ds, opened = _h5_info(f, path, group, options)
    except BaseException:
        f.close()
        raise

    def closer():
        for o in opened:
            o.close()
        f.close()

    return CaptureReader(info, ds, closer)


def _not_hdf5_hint(path):
    """A file taken for HDF5 (by its suffix) that is not: say which ``--format`` to give."""
    p = Path(path)
    try:
        with open(p, "rb") as fp:
            head = fp.read(8)
    except OSError:
        return  # open_h5_read reports it
    if head and head != b"\x89HDF\r\n\x1a\n" and not p.name.lower().endswith(FORMATS["hdf5"]):
        raise InputError(f"not an HDF5 file, and the suffix does not say what it is: give "
                         f"--format ({', '.join(FORMATS)})", path=p, field="--format")


_H5_DIRECT_LOCK = threading.Lock()


class _H5Direct:
    """Samples of an unfiltered 1-D HDF5 dataset read straight from the file's bytes.

    A contiguous dataset, or a chunked one without filters (no compression,
    shuffle, checksum), holds its samples as stored at known file offsets
    (``H5Dget_offset``, ``H5Dget_chunk_info``); ``os.preadv`` copies them into the
    caller's buffer once, where HDF5 copies them through its chunk cache, and
    releases the GIL while it reads (the other analysis threads go on).  Used for
    native-order samples in a plain file (sec2 driver, no user block); anything
    else, or a chunk not written, falls back to h5py.
    """

    def __init__(self, path, itemsize, offset, chunk, dsid):
        self._fd = os.open(path, os.O_RDONLY)
        self._itemsize = int(itemsize)
        self._offset = offset           # contiguous: file offset of sample 0
        self._chunk = chunk             # chunked: samples per chunk
        self._dsid = dsid
        self._where = {}                # chunk index -> file offset (None: not written)

    @classmethod
    def of(cls, ds):
        """The reader of dataset ``ds``, or False if its bytes are not plain in the file."""
        if not hasattr(os, "preadv"):
            return False
        try:
            f = ds.file
            if f.driver != "sec2" or f.userblock_size != 0 or ds.ndim != 1 \
                    or not ds.dtype.isnative or ds.dtype.shape:
                return False
            dcpl = ds.id.get_create_plist()
            if dcpl.get_nfilters() != 0 or dcpl.get_external_count() != 0:
                return False
            layout = dcpl.get_layout()
            if layout == h5py.h5d.CONTIGUOUS:
                off = ds.id.get_offset()
                if off is None:
                    return False
                return cls(f.filename, ds.dtype.itemsize, int(off), None, ds.id)
            if layout == h5py.h5d.CHUNKED:
                return cls(f.filename, ds.dtype.itemsize, None, int(dcpl.get_chunk()[0]),
                           ds.id)
        except (AttributeError, OSError, ValueError, TypeError, RuntimeError):
            pass
        return False

    def close(self):
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def _pread(self, pos, dst):
        while len(dst):
            k = os.preadv(self._fd, [dst], pos)
            if k <= 0:
                raise EOFError(f"file ends at byte {pos}")
            pos += k
            dst = dst[k:]

    def read_into(self, start, out):
        """Fill ``out`` with samples ``start:start + len(out)``; False (h5py reads) if a
        chunk of them is not in the file."""
        mv = memoryview(out).cast("B")
        isz, count = self._itemsize, out.shape[0]
        if self._chunk is None:
            self._pread(self._offset + start * isz, mv)
            return True
        L = self._chunk
        spans = []
        where = self._where
        for c in range(start // L, (start + count - 1) // L + 1):
            off = where.get(c, -1)
            if off == -1:
                try:
                    info = self._dsid.get_chunk_info_by_coord((c * L,))
                    off = info.byte_offset
                    off = None if off is None or info.size != L * isz else int(off)
                except (OSError, ValueError, TypeError, RuntimeError):
                    off = None
                if len(where) > 65536:
                    where = self._where = {}
                where[c] = off
            if off is None:
                return False
            a, b = max(start, c * L), min(start + count, (c + 1) * L)
            spans.append((off + (a - c * L) * isz, (a - start) * isz, (b - start) * isz))
        for pos, i0, i1 in spans:
            self._pread(pos, mv[i0:i1])
        return True


class _ChunkMap:
    """Samples of a raw file, memory-mapped one chunk at a time.

    Each read maps just the requested range and copies it out, so the resident
    memory stays bounded by one chunk however long the file (a single mapping
    of the whole file would keep every page touched resident while open).
    """

    def __init__(self, path, dtype, offset, n, *, field):
        self.path, self.dtype, self.offset, self.n = Path(path), np.dtype(dtype), int(offset), n
        self.field = field
        if n == 0:
            raise InputError("empty capture (0 samples)", path=path, field=field)
        need = self.offset + n * self.dtype.itemsize
        if self.path.stat().st_size < need:
            raise InputError(f"file holds {self.path.stat().st_size} B, {need} B expected "
                             f"(truncated?)", path=path, field=field)

    def __getitem__(self, sl):
        start, stop, _ = sl.indices(self.n)
        count = max(stop - start, 0)
        if count == 0:
            return np.empty((0,) + self.dtype.shape, self.dtype.base)
        mm = np.memmap(self.path, dtype=self.dtype, mode="r",
                       offset=self.offset + start * self.dtype.itemsize, shape=(count,))
        out = np.array(mm)
        del mm
        return out

    def read_into(self, start, out):
        """Copy samples ``start:start + len(out)`` into ``out`` (1-D, same native dtype);
        False (nothing read) for another type."""
        if self.dtype.shape or out.dtype != self.dtype or not self.dtype.isnative:
            return False
        count = out.shape[0]
        if start < 0 or start + count > self.n:
            return False
        mm = np.memmap(self.path, dtype=self.dtype, mode="r",
                       offset=self.offset + start * self.dtype.itemsize, shape=(count,))
        np.copyto(out, mm)
        del mm
        return True


def _read_json(path, *, what):
    p = Path(path)
    if not p.exists():
        raise InputError(f"no such file ({what})", path=p)
    try:
        with open(p, encoding="utf-8") as fp:
            meta = json.load(fp)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(f"not valid JSON ({e})", path=p) from None
    if not isinstance(meta, dict):
        raise InputError("expected a JSON object", path=p, value=type(meta).__name__)
    return meta


def _sigmf_paths(path):
    base = _sigmf_base(path)
    return base.with_name(base.name + ".sigmf-meta"), base.with_name(base.name + ".sigmf-data")


def _sigmf_probe(path, options=None):
    """Validate a SigMF recording; return (info, data path, numpy dtype, byte offset)."""
    import sigmf
    from sigmf import error as sigmf_error

    meta_path, data_path = _sigmf_paths(path)
    meta = _read_json(meta_path, what="SigMF metadata")
    try:
        import jsonschema

        schema_errors = (jsonschema.exceptions.ValidationError,)
    except ImportError:  # pragma: no cover - sigmf depends on jsonschema
        schema_errors = ()
    try:
        with warnings.catch_warnings():
            # be lenient on read: an undeclared ``ldv:`` namespace only warns in sigmf 1.x
            warnings.simplefilter("ignore", DeprecationWarning)
            sf = sigmf.SigMFFile(metadata=meta, skip_checksum=True)
            sf.validate()
    except (sigmf_error.SigMFError, ValueError, KeyError, TypeError, *schema_errors) as e:
        msg = " ".join(str(e).split("\n\n")[0].split())[:200]
        raise InputError(f"invalid SigMF metadata: {msg}", path=meta_path) from None
    glob = meta.get("global", {})
    datatype = glob.get("core:datatype")
    if datatype not in _SIGMF_DTYPES:
        raise InputError("unsupported SigMF datatype (expected e.g. ri16_le, rf32_le, ci16_le, "
                         "cf32_le)", path=meta_path, field="core:datatype", value=datatype)
    nch = glob.get("core:num_channels", 1)
    if nch != 1:
        raise InputError("only single-channel recordings are supported", path=meta_path,
                         field="core:num_channels", value=nch)
    fs = glob.get("core:sample_rate")
    if fs is None:
        raise InputError("missing field", path=meta_path, field="core:sample_rate")

    def get(k):
        return fs if k == "sample_rate_hz" else glob.get(f"ldv:{k}")

    dt = _SIGMF_DTYPES[datatype]
    stype = sample_type(dt, (1,), path=meta_path, field="core:datatype")
    meta_v = resolve_metadata(get, options, path=meta_path, iq=stype.startswith("c"),
                              field_of=lambda k: "core:sample_rate" if k == "sample_rate_hz"
                              else f"ldv:{k}")
    dataset = glob.get("core:dataset")
    if dataset:
        data_path = meta_path.parent / dataset
    if not data_path.exists():
        raise InputError("SigMF data file missing", path=data_path)
    caps = meta.get("captures") or [{}]
    offset = int(caps[0].get("core:header_bytes", 0) or 0)
    trailing = int(glob.get("core:trailing_bytes", 0) or 0)
    nbytes = data_path.stat().st_size - offset - trailing
    if nbytes < 0 or nbytes % dt.itemsize:
        raise InputError(f"data file size {data_path.stat().st_size} B is not a whole number "
                         f"of {dt.itemsize}-byte samples (truncated?)", path=data_path)
    n = nbytes // dt.itemsize
    if n == 0:
        raise InputError("empty capture (0 samples)", path=data_path)
    stated = glob.get("ldv:n_samples")
    if stated is not None and stated != n:
        raise InputError(f"data file holds {n} samples, the metadata states {stated} "
                         f"(truncated?)", path=data_path, field="ldv:n_samples", value=n)
    info = CaptureInfo(path=str(meta_path), group=None, format="sigmf", n_samples=int(n),
                       dtype=stype, **meta_v)
    return info, data_path, dt, offset


def _open_sigmf(path, group=None, options=None):
    info, data_path, dt, offset = _sigmf_probe(path, options)
    src = _ChunkMap(data_path, dt, offset, info.n_samples, field="samples")
    return CaptureReader(info, src, lambda: None)


def _npy_probe(path, options=None):
    npy_path, json_path = _npy_paths(path)
    if not npy_path.exists():
        raise InputError("no such file", path=npy_path)
    # the sidecar is optional: without it every field comes from the options (flags)
    meta = _read_json(json_path, what="JSON sidecar of the .npy capture") \
        if json_path.exists() else {}
    try:
        arr = np.load(npy_path, mmap_mode="r", allow_pickle=False)
    except Exception as e:  # noqa: BLE001 - a garbled header raises SyntaxError, TokenError...
        if isinstance(e, InputError):
            raise
        msg = " ".join(str(e).split())[:160]
        raise InputError(f"not a readable .npy file (truncated or corrupt?): {msg}",
                         path=npy_path) from None
    dtype = sample_type(arr.dtype, arr.shape, path=npy_path, field="samples")
    if arr.ndim == 2 and arr.flags.f_contiguous and not arr.flags.c_contiguous:
        raise InputError("I/Q pairs must be stored row by row (C order)", path=npy_path,
                         field="fortran_order", value=True)
    if arr.shape[0] == 0:
        raise InputError("empty capture (0 samples)", path=npy_path, field="samples")
    meta_path = json_path if json_path.exists() else npy_path
    meta_v = resolve_metadata(meta.get, options, path=meta_path, iq=dtype.startswith("c"),
                              field_of=lambda k: k)
    info = CaptureInfo(path=str(npy_path), group=None, format="npy", n_samples=int(arr.shape[0]),
                       dtype=dtype, **meta_v)
    return info, arr


def _open_npy(path, group=None, options=None):
    info, arr = _npy_probe(path, options)
    src = _ChunkMap(info.path, np.dtype((arr.dtype, (2,))) if info.dtype in _PAIR_BASE
                    else arr.dtype, arr.offset, info.n_samples, field="samples")
    del arr
    return CaptureReader(info, src, lambda: None)


_OPENERS = {"hdf5": _open_hdf5, "sigmf": _open_sigmf, "npy": _open_npy}


# --- several captures of one drive ------------------------------------------------------------
def list_captures(path, *, options=None) -> list[CaptureInfo]:
    """Describe the captures of a drive/bench file, sorted by start time.

    Parameters
    ----------
    path : str or os.PathLike
        An HDF5 file with ``/ldv/captures/<name>`` groups (external links
        followed) or a ``/capture`` group; or a capture of another format.
    options : CaptureOptions, optional
        As for :func:`open_capture` (applied to every capture of the file).

    Returns
    -------
    list of CaptureInfo
        In time order.

    Raises
    ------
    InputError
        No captures, an invalid capture, captures that overlap in time or
        differ in sample rate.
    """
    fmt = capture_format(path, None if options is None else options.format)
    if fmt != "hdf5":
        with open_capture(path, options=options) as r:
            return [r.info]
    _not_hdf5_hint(path)
    infos = []
    from .formats import wrap_errors

    with open_h5_read(path) as f, wrap_errors(path, "HDF5 drive or capture file (corrupt?)"):
        if "ldv" in f and isinstance(f["ldv"], h5py.Group) and "captures" in f["ldv"]:
            caps = f["ldv/captures"]
            if not isinstance(caps, h5py.Group) or len(caps) == 0:
                raise InputError("no captures in the group", path=path, field="/ldv/captures")
            for name in caps:
                info, _, opened = _h5_info(f, path, f"/ldv/captures/{name}", options)
                for o in opened:
                    o.close()
                infos.append(info)
        elif "capture" in f:
            info, _, opened = _h5_info(f, path, "/capture", options)
            for o in opened:
                o.close()
            infos.append(info)
        else:
            raise InputError("no /ldv/captures group and no /capture group", path=path,
                             field="/ldv/captures")
    return check_capture_sequence(infos, path=path)


def check_capture_sequence(infos, *, path=None):
    """Sort captures by start time and check they form one drive's record.

    Raises InputError if their sample rates differ or two overlap in time (by
    more than half a sample).  Returns the sorted list.
    """
    infos = sorted(infos, key=lambda i: i.start_time_s)
    for a, b in zip(infos, infos[1:], strict=False):
        if b.sample_rate_hz != a.sample_rate_hz:
            raise InputError(f"mixed sample rates across captures ({a.group or a.path}: "
                             f"{a.sample_rate_hz} Hz)", path=path or b.path,
                             field=f"{b.group or b.path}@sample_rate_hz",
                             value=b.sample_rate_hz)
        if b.start_time_s < a.end_time_s - 0.5 / a.sample_rate_hz:
            raise InputError(f"captures overlap in time: {a.group or a.path} ends at "
                             f"{a.end_time_s:.9g} s", path=path or b.path,
                             field=f"{b.group or b.path}@start_time_s", value=b.start_time_s)
    return infos


# --- writing ---------------------------------------------------------------------------------
class CaptureWriter:
    """Write a capture block by block (atomic, bounded memory).

    Parameters
    ----------
    path : str or os.PathLike
        Output file: HDF5 (any name), ``NAME.sigmf-meta``, ``NAME.npy``, or a
        format of :mod:`ldvsig.formats` (``.csv``, ``.wav``, ``.tdms``, ``.bin``).
    sample_rate_hz : float
        ADC sample rate, Hz.
    start_time_s : float
        Time of sample 0 in the drive's time base, s.
    wavelength_m : float
        Laser wavelength, m.
    beam_angle_deg : float
        Beam angle theta, deg.
    volts_per_count : float, optional
        ADC scale, V per count.
    frequency_shift_hz : float, optional
        Acousto-optic frequency shift, Hz, in [0, fs/2) (default None: not
        written, read back as 0).
    format : str, optional
        One of :data:`FORMATS` (default: from the file name, :func:`capture_format`).
    dtype : str, optional
        Stored type, a :data:`SAMPLE_TYPES` name (default: int16 if the first
        block is int16, complex64 if it is complex, ``ci16`` etc. for ``(n, 2)``
        integer I/Q pairs, else float32).
    group : str, optional
        HDF5 group (default ``"/capture"``).
    attrs : dict, optional
        Extra attributes (HDF5 group attributes / ``ldv:`` SigMF fields / JSON keys).
    compression : {None, "lzf", "gzip"}, optional
        HDF5 chunk compression (default None: fastest to write and read).

    Notes
    -----
    Use as a context manager; the file appears under its name only when the
    block exits without an exception.  For HDF5, :attr:`h5` gives the open
    file so that further groups (e.g. a simulator's ``/truth``) can be added
    before it closes.
    """

    def __init__(self, path, *, sample_rate_hz, start_time_s, wavelength_m, beam_angle_deg,
                 volts_per_count=None, format=None, dtype=None, group="/capture", attrs=None,
                 compression=None, frequency_shift_hz=None):
        self.path = Path(path)
        self.format = capture_format(path, format)
        vals = {"sample_rate_hz": sample_rate_hz, "start_time_s": start_time_s,
                "wavelength_m": wavelength_m, "beam_angle_deg": beam_angle_deg,
                "volts_per_count": volts_per_count}
        fs, t0, wl, th, vpc = _check_attrs(vals.get, path=path, prefix="")
        self._attrs = {"sample_rate_hz": fs, "start_time_s": t0, "wavelength_m": wl,
                       "beam_angle_deg": th}
        if vpc is not None:
            self._attrs["volts_per_count"] = vpc
        self._dtype_name = None if dtype is None else _check_dtype(dtype, path=path,
                                                                     field="dtype")
        if frequency_shift_hz is not None:
            self._attrs["frequency_shift_hz"] = _check_shift(
                frequency_shift_hz, fs, path=path, field="frequency_shift_hz",
                iq=self._dtype_name is not None and self._dtype_name.startswith("c"))
        self._extra = dict(attrs or {})
        self.group = group
        if compression not in (None, "lzf", "gzip"):
            raise InputError("compression must be None, 'lzf' or 'gzip'", field="compression",
                             value=compression)
        self._compression = compression
        self.n_samples = 0
        self.info = None
        self._stack = None
        self._started = False
        self._sink = None
        self.h5 = None

    @property
    def _dtype(self):
        return None if self._dtype_name is None else storage_dtype(self._dtype_name)

    # context management
    def __enter__(self):
        self._stack = contextlib.ExitStack()
        try:
            if self.format == "hdf5":
                tmp = self._stack.enter_context(atomic_path(self.path))
                self.h5 = h5py.File(tmp, "w")
                self._stack.callback(self._close_h5)
                self._target = self.path
            elif self.format == "sigmf":
                meta_path, data_path = _sigmf_paths(self.path)
                self._meta_tmp = self._stack.enter_context(atomic_path(meta_path))
                data_tmp = self._stack.enter_context(atomic_path(data_path))
                self._fp = open(data_tmp, "wb")
                self._stack.callback(self._fp.close)
                self._hash = hashlib.sha512()
                self._target = meta_path
            elif self.format == "npy":
                npy_path, json_path = _npy_paths(self.path)
                self._json_tmp = self._stack.enter_context(atomic_path(json_path))
                npy_tmp = self._stack.enter_context(atomic_path(npy_path))
                self._fp = open(npy_tmp, "wb")
                self._stack.callback(self._fp.close)
                self._target = npy_path
            else:
                from . import formats

                self._sink = formats.module(self.format).Sink(self.path, self._stack)
                self._target = self._sink.target
        except BaseException:
            self._stack.close()
            raise
        return self

    def _close_h5(self):
        if self.h5 is not None:
            self.h5.close()
            self.h5 = None

    def __exit__(self, et, ev, tb):
        if et is None:
            try:
                self._finish()
            except BaseException as e:
                if not self._stack.__exit__(type(e), e, e.__traceback__):
                    raise
                return False
        return self._stack.__exit__(et, ev, tb)

    def _meta(self):
        """Every attribute to record: the LDV metadata, the sample type, the extras."""
        return {**self._attrs, "dtype": self._dtype_name, **self._extra}

    def _first_block(self, block):
        if self._dtype_name is None:
            if block.ndim == 2:
                self._dtype_name = sample_type(block.dtype, block.shape, path=self.path,
                                               field="adc")
            elif block.dtype == np.int16:
                self._dtype_name = "int16"
            elif block.dtype.kind == "c":
                self._dtype_name = "complex128" if block.dtype.itemsize == 16 else "complex64"
            else:
                self._dtype_name = "float32"
        sdt = self._dtype
        if self.format == "hdf5":
            g = self.h5.require_group(self.group)
            self._ds = g.create_dataset("adc", shape=(0,) + sdt.shape,
                                        maxshape=(None,) + sdt.shape, dtype=sdt.base,
                                        chunks=(_H5_CHUNK // max(1, sdt.itemsize // 2),)
                                        + sdt.shape, compression=self._compression)
            for k, v in {**self._attrs, **self._extra}.items():
                g.attrs[k] = v
        elif self.format == "npy":
            self._npy_header_len = len(self._npy_header(10 ** 15))
            self._fp.write(b"\0" * self._npy_header_len)
        elif self._sink is not None:
            self._sink.start(self._dtype_name, self._meta())

    def append(self, block):
        """Append samples: (n,) real or complex, or (n, 2) I/Q pairs.

        Parameters
        ----------
        block : array_like, shape (n,) or (n, 2)
            Samples in the stored unit (counts for integer types); values are
            rounded to integers for integer types, and must fit them.
        """
        if self._stack is None:
            raise ValueError("use CaptureWriter as a context manager")
        block = np.asarray(block)
        if block.ndim not in (1, 2) or (block.ndim == 2 and block.shape[1] != 2):
            raise InputError("capture blocks must be (n,) samples or (n, 2) I/Q pairs",
                             field="adc", value=block.shape)
        if block.dtype.kind not in "iufc":
            raise InputError("samples must be numbers", field="adc", value=str(block.dtype))
        if block.shape[0] == 0:
            return
        if not self._started:
            self._first_block(block)
            self._started = True
        block = _to_stored(block, self._dtype_name, offset=self.n_samples)
        n0 = self.n_samples
        if self.format == "hdf5":
            self._ds.resize((n0 + block.shape[0],) + block.shape[1:])
            self._ds[n0:] = block
        elif self._sink is not None:
            self._sink.write(block)
        else:
            block = np.ascontiguousarray(block, dtype=block.dtype.newbyteorder("<"))
            buf = memoryview(block).cast("B")
            self._fp.write(buf)
            if self.format == "sigmf":
                self._hash.update(buf)
        self.n_samples = n0 + block.shape[0]

    def _npy_header(self, n, length=None):
        """A .npy (version 1.0) header for ``n`` samples, padded to ``length`` bytes."""
        sdt = self._dtype
        d = {"descr": np.lib.format.dtype_to_descr(sdt.base.newbyteorder("<")),
             "fortran_order": False, "shape": (int(n),) + sdt.shape}
        body = repr(d).encode("latin1")
        if length is None:
            length = 10 + len(body) + 1
            length += (-length) % 64
        body = body.ljust(length - 11, b" ") + b"\n"
        return b"\x93NUMPY\x01\x00" + len(body).to_bytes(2, "little") + body

    def _finish(self):
        if self.n_samples == 0:
            raise InputError("no samples written (empty capture)", path=self.path, field="adc")
        a = self._attrs
        if self.format == "hdf5":
            self._close_h5()
        elif self.format == "sigmf":
            import sigmf

            self._fp.close()
            kind = _SIGMF_NAME[self._dtype_name]
            glob = {"core:datatype": kind, "core:sample_rate": a["sample_rate_hz"],
                    "core:num_channels": 1, "core:sha512": self._hash.hexdigest(),
                    "core:recorder": "ldv-workbench",
                    "core:description": "LDV photodetector capture ("
                    + ("I/Q samples)" if self._dtype_name.startswith("c") else "real samples)"),
                    "core:extensions": [dict(SIGMF_EXTENSION)],
                    "ldv:wavelength_m": a["wavelength_m"],
                    "ldv:beam_angle_deg": a["beam_angle_deg"],
                    "ldv:start_time_s": a["start_time_s"]}
            for k in ("volts_per_count", "frequency_shift_hz"):
                if k in a:
                    glob[f"ldv:{k}"] = a[k]
            glob["ldv:n_samples"] = int(self.n_samples)
            for k, v in self._extra.items():
                glob[k if ":" in k else f"ldv:{k}"] = _jsonable(v)
            sf = sigmf.SigMFFile(global_info=glob)
            sf.add_capture(0, metadata={})
            sf.validate()
            with open(self._meta_tmp, "w", encoding="utf-8") as fp:
                sf.dump(fp, pretty=True)
                fp.write("\n")
        elif self.format == "npy":
            head = self._npy_header(self.n_samples, self._npy_header_len)
            self._fp.seek(0)
            self._fp.write(head)
            self._fp.close()
            meta = {**a, "volts_per_count": a.get("volts_per_count")}
            meta.update({k: _jsonable(v) for k, v in self._extra.items()})
            with open(self._json_tmp, "w", encoding="utf-8") as fp:
                json.dump(meta, fp, indent=1)
                fp.write("\n")
        else:
            self._sink.finish(self.n_samples)
        self.info = CaptureInfo(path=str(self._target),
                                group=self.group if self.format == "hdf5" else None,
                                format=self.format, n_samples=self.n_samples,
                                sample_rate_hz=a["sample_rate_hz"],
                                start_time_s=a["start_time_s"], wavelength_m=a["wavelength_m"],
                                beam_angle_deg=a["beam_angle_deg"],
                                volts_per_count=a.get("volts_per_count"),
                                dtype=self._dtype_name,
                                frequency_shift_hz=a.get("frequency_shift_hz", 0.0))


#: SigMF ``core:datatype`` written for each sample type.
_SIGMF_NAME = {"int8": "ri8", "uint8": "ru8", "int16": "ri16_le", "uint16": "ru16_le",
               "int32": "ri32_le", "float32": "rf32_le", "float64": "rf64_le",
               "complex64": "cf32_le", "complex128": "cf64_le", "ci8": "ci8",
               "ci16": "ci16_le", "ci32": "ci32_le", "cf32": "cf32_le", "cf64": "cf64_le"}


def _to_stored(block, name, *, offset=0, path=None):
    """Samples ``block`` ((n,) or (n, 2)) converted to the stored type ``name``.

    Integer types: floats are rounded, and every value must fit (else InputError);
    float and complex types: every value must be finite.  I/Q types take complex
    samples or (n, 2) pairs; real types take (n,) real samples.
    """
    sdt = storage_dtype(name)
    pairs = name in _PAIR_BASE
    want_c = name.startswith("complex")
    if block.ndim == 2:
        if not (pairs or want_c):
            raise InputError(f"(n, 2) I/Q pairs given for a real capture of {name}", path=path,
                             field="adc", value=block.shape)
        if block.dtype.kind == "c":
            raise InputError("I/Q pairs must be real numbers", path=path, field="adc",
                             value=str(block.dtype))
        if want_c:
            block = block[:, 0] + 1j * block[:, 1]
    elif block.dtype.kind == "c":
        if not (pairs or want_c):
            raise InputError(f"complex samples given for a real capture of {name}", path=path,
                             field="adc", value=str(block.dtype))
        if pairs:
            block = np.stack([block.real, block.imag], axis=-1)
    elif pairs or want_c:
        raise InputError(f"real samples given for an I/Q capture of {name}", path=path,
                         field="adc", value=str(block.dtype))
    base = sdt.base if pairs else sdt
    if base.kind in "iu":
        if block.dtype.kind == "f" and not np.isfinite(block).all():
            k = int(np.flatnonzero(~np.isfinite(block).reshape(len(block), -1).all(-1))[0])
            raise InputError(f"non-finite sample at index {offset + k}", path=path, field="adc")
        if block.dtype != base:
            lim = np.iinfo(base)
            lo, hi = block.min(), block.max()
            if lo < lim.min - 0.5 or hi > lim.max + 0.5:
                raise InputError(f"sample outside the {base} range", path=path, field="adc",
                                 value=float(hi if hi > lim.max else lo))
            block = np.rint(block).astype(base) if block.dtype.kind == "f" else \
                block.astype(base)
        return block
    block = block.astype(base, copy=False)
    if not np.isfinite(block).all():
        k = int(np.flatnonzero(~np.isfinite(block).reshape(len(block), -1).all(-1))[0])
        raise InputError(f"non-finite sample at index {offset + k}", path=path, field="adc",
                         value=complex(block[k]) if block.dtype.kind == "c" else None)
    return block


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v


def write_capture(path, adc, *, sample_rate_hz, start_time_s, wavelength_m, beam_angle_deg,
                  volts_per_count=None, format=None, group="/capture", attrs=None,
                  compression=None, block_samples=1 << 22,
                  frequency_shift_hz=None, dtype=None) -> CaptureInfo:
    """Write a whole capture atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Output file (see :class:`CaptureWriter`).
    adc : array_like, shape (n,) or (n, 2)
        Samples: int16 counts, float (stored as float32), complex (complex64),
        (n, 2) I/Q pairs; or as ``dtype`` says.
    sample_rate_hz, start_time_s, wavelength_m, beam_angle_deg, volts_per_count, format, group,
    attrs, compression, frequency_shift_hz, dtype
        As for :class:`CaptureWriter` (Hz, s, m, deg, V/count, Hz).
    block_samples : int, optional
        Samples per write.

    Returns
    -------
    CaptureInfo
        Description of the written capture.
    """
    adc = np.asarray(adc)
    if adc.ndim not in (1, 2) or (adc.ndim == 2 and adc.shape[1] != 2):
        raise InputError("samples must be (N,) or (N, 2) I/Q pairs", field="adc",
                         value=adc.shape)
    if adc.size == 0:
        raise InputError("empty capture (0 samples)", path=path, field="adc")
    with CaptureWriter(path, sample_rate_hz=sample_rate_hz, start_time_s=start_time_s,
                       wavelength_m=wavelength_m, beam_angle_deg=beam_angle_deg,
                       volts_per_count=volts_per_count, format=format, group=group,
                       attrs=attrs, compression=compression, dtype=dtype,
                       frequency_shift_hz=frequency_shift_hz) as w:
        for i in range(0, adc.size, block_samples):
            w.append(adc[i:i + block_samples])
    return w.info


def write_capture_group(h5group, adc, *, sample_rate_hz, start_time_s, wavelength_m,
                        beam_angle_deg, volts_per_count=None, attrs=None,
                        frequency_shift_hz=None):
    """Write a capture into an open HDF5 group laid out as ``/capture`` (not atomic by itself).

    For drive and bench files (``/ldv/captures/<name>``), written inside the
    caller's own :func:`~ldvsig.atomic.atomic_path` block.

    Parameters
    ----------
    h5group : h5py.Group
        The (new, empty) capture group.
    adc : array_like, shape (n,)
        int16 counts or float samples (stored as float32).
    sample_rate_hz, start_time_s, wavelength_m, beam_angle_deg, volts_per_count : float
        As for :class:`CaptureWriter` (Hz, s, m, deg, V/count).
    attrs : dict, optional
        Extra group attributes.
    frequency_shift_hz : float, optional
        Acousto-optic frequency shift, Hz (default None: not written).
    """
    vals = {"sample_rate_hz": sample_rate_hz, "start_time_s": start_time_s,
            "wavelength_m": wavelength_m, "beam_angle_deg": beam_angle_deg,
            "volts_per_count": volts_per_count}
    prefix = h5group.name.rstrip("/") + "@"
    fs, t0, wl, th, vpc = _check_attrs(vals.get, path=h5group.file.filename, prefix=prefix)
    shift = None if frequency_shift_hz is None else _check_shift(
        frequency_shift_hz, fs, path=h5group.file.filename, field=f"{prefix}frequency_shift_hz")
    adc = np.asarray(adc)
    if adc.ndim not in (1, 2) or adc.shape[0] == 0:
        raise InputError("samples must be a non-empty (N,) or (N, 2) array", field="adc",
                         value=adc.shape)
    name = sample_type(adc.dtype, adc.shape, path=h5group.file.filename, field="adc") \
        if adc.ndim == 2 or adc.dtype == np.int16 or adc.dtype.kind == "c" else "float32"
    adc = _to_stored(adc, name)
    h5group.create_dataset("adc", data=adc, maxshape=(None,) + adc.shape[1:],
                           chunks=(min(_H5_CHUNK, adc.shape[0]),) + adc.shape[1:])
    for k, v in {"sample_rate_hz": fs, "start_time_s": t0, "wavelength_m": wl,
                 "beam_angle_deg": th, **({} if vpc is None else {"volts_per_count": vpc}),
                 **({} if shift is None else {"frequency_shift_hz": shift}),
                 **(attrs or {})}.items():
        h5group.attrs[k] = v


def link_capture(h5file, name, capture_path, *, group="/capture", relative_to=None):
    """Add ``/ldv/captures/<name>`` as an HDF5 external link to a capture file's group.

    Parameters
    ----------
    h5file : h5py.File
        The drive or bench file, open for writing.
    name : str
        Name of the capture inside ``/ldv/captures``.
    capture_path : str or os.PathLike
        The capture file (validated here).
    group : str, optional
        Its capture group (default ``"/capture"``).
    relative_to : str or os.PathLike, optional
        Store the link's file name relative to this folder (normally the drive
        file's final folder) so the pair can be moved together.
    """
    with open_capture(capture_path, group=group) as r:
        info = r.info
    if info.format != "hdf5":
        raise InputError("only HDF5 captures can be linked", path=capture_path,
                         value=info.format)
    target = Path(info.path)
    if relative_to is not None:
        target = Path(os.path.relpath(target.resolve(), Path(relative_to).resolve()))
    caps = h5file.require_group("/ldv/captures")
    caps[name] = h5py.ExternalLink(str(target), info.group)
    return info
