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

Readers return float32 volts (``counts * volts_per_count``; plain counts when
the capture states no scale).  Every problem with a file is an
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
import types
import warnings
from pathlib import Path

import h5py
import numpy as np

from .atomic import atomic_path
from .errors import InputError
from .hdf5 import open_h5_read

__all__ = ["CaptureInfo", "CaptureReader", "CaptureWriter", "open_capture", "list_captures",
           "write_capture", "write_capture_group", "link_capture", "check_capture_sequence",
           "capture_format", "SIGMF_EXTENSION"]

#: The SigMF extension declaration written into ``core:extensions``.
SIGMF_EXTENSION = types.MappingProxyType({"name": "ldv", "version": "1.0.0", "optional": True})

_ATTRS = ("sample_rate_hz", "start_time_s", "wavelength_m", "beam_angle_deg")
_SIGMF_DTYPES = {"ri16_le": np.dtype("<i2"), "rf32_le": np.dtype("<f4"),
                 "ri16_be": np.dtype(">i2"), "rf32_be": np.dtype(">f4")}
_SIGMF_SUFFIXES = (".sigmf-meta", ".sigmf-data")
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
        Stored sample type, ``"int16"`` or ``"float32"``.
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
    def duration_s(self) -> float:
        """Length of the capture, s (``n_samples / sample_rate_hz``)."""
        return self.n_samples / self.sample_rate_hz

    @property
    def end_time_s(self) -> float:
        """Time just after the last sample, s (``start_time_s + duration_s``)."""
        return self.start_time_s + self.duration_s


def capture_format(path) -> str:
    """The capture format implied by a file name: ``"sigmf"``, ``"npy"`` or ``"hdf5"``.

    ``.sigmf-meta`` / ``.sigmf-data`` -> SigMF, ``.npy`` -> NumPy (+ JSON sidecar),
    anything else -> HDF5.
    """
    name = str(path).lower()
    if name.endswith(_SIGMF_SUFFIXES):
        return "sigmf"
    if name.endswith(".npy"):
        return "npy"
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
def _number(value, *, path, field, positive=False, optional=False):
    """A finite real scalar from an attribute, else InputError."""
    if value is None:
        if optional:
            return None
        raise InputError("missing attribute", path=path, field=field)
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


def _check_attrs(get, *, path, prefix):
    """Validate the LDV attributes; ``get(name)`` returns the raw value or None."""
    fs = _number(get("sample_rate_hz"), path=path, field=f"{prefix}sample_rate_hz", positive=True)
    t0 = _number(get("start_time_s"), path=path, field=f"{prefix}start_time_s")
    wl = _number(get("wavelength_m"), path=path, field=f"{prefix}wavelength_m", positive=True)
    if not 1e-7 <= wl <= 1e-4:
        raise InputError("wavelength must be in metres (1e-7..1e-4)", path=path,
                         field=f"{prefix}wavelength_m", value=wl)
    th = _number(get("beam_angle_deg"), path=path, field=f"{prefix}beam_angle_deg")
    if not 0.0 <= th < 90.0:
        raise InputError("beam angle must be in [0, 90) deg", path=path,
                         field=f"{prefix}beam_angle_deg", value=th)
    vpc = _number(get("volts_per_count"), path=path, field=f"{prefix}volts_per_count",
                  positive=True, optional=True)
    return fs, t0, wl, th, vpc


def _check_shift(value, fs, *, path, field):
    """The optional frequency shift attribute, Hz: 0.0 if absent, else in [0, fs/2)."""
    shift = _number(value, path=path, field=field, optional=True)
    if shift is None:
        return 0.0
    if not 0.0 <= shift < fs / 2:
        raise InputError(f"frequency shift must be in [0, fs/2 = {fs / 2:g}) Hz", path=path,
                         field=field, value=shift)
    return shift


def _check_dtype(dt, *, path, field):
    dt = np.dtype(dt)
    if dt.kind == "c":
        raise InputError("complex samples not supported (an LDV photodetector signal is real; "
                         "expected int16 or float32)", path=path, field=field, value=str(dt))
    if (dt.kind, dt.itemsize) == ("i", 2):
        return "int16"
    if (dt.kind, dt.itemsize) == ("f", 4):
        return "float32"
    raise InputError("unsupported sample type (expected int16 or float32)", path=path,
                     field=field, value=str(dt))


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
        self._is_float = info.dtype == "float32"

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        """Release the file (idempotent)."""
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
        return "samples"

    def read_raw(self, start, count, *, check_finite=True):
        """Samples ``start .. start+count-1`` in their stored type (int16 or float32).

        Parameters
        ----------
        start, count : int
            First sample index and number of samples; must lie inside the capture.
        check_finite : bool
            Raise on NaN or infinite float samples (False: return them; the signal
            pipeline marks such frames invalid instead).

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
        try:
            raw = np.asarray(self._src[start:start + count])
        except (OSError, ValueError, KeyError) as e:
            raise InputError(f"cannot read samples {start}..{start + count} (truncated or "
                             f"corrupt file: {e})", path=self.info.path,
                             field=self._field()) from None
        if raw.dtype.byteorder not in "=|":
            raw = raw.astype(raw.dtype.newbyteorder("="))
        if self._is_float and check_finite:
            self._check_finite(raw, start)
        return raw

    def _check_finite(self, raw, start):
        if not np.isfinite(raw).all():
            k = int(np.flatnonzero(~np.isfinite(raw))[0])
            raise InputError(f"non-finite sample at index {start + k}", path=self.info.path,
                             field=self._field(), value=float(raw[k]))

    def read(self, start, count, *, out=None):
        """Samples ``start .. start+count-1`` as float32 volts.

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
        if out is not None:
            if out.shape != (int(count),) or out.dtype != np.float32:
                raise ValueError(f"out must be float32 of shape ({count},), got {out.dtype} "
                                 f"{out.shape}")
            if self._scale is not None:
                np.multiply(raw, self._scale, out=out, casting="unsafe")
            else:
                out[...] = raw
            return out
        res = raw.astype(np.float32, copy=not raw.flags.writeable or raw.base is not None)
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
def open_capture(path, *, group="/capture") -> CaptureReader:
    """Open a capture for reading, validating it.

    Parameters
    ----------
    path : str or os.PathLike
        HDF5 capture/drive/bench file, ``NAME.sigmf-meta`` (or ``.sigmf-data``),
        or ``NAME.npy`` (with ``NAME.json`` beside it).
    group : str, optional
        HDF5 group of the capture: ``"/capture"`` (default) or a drive file's
        ``"/ldv/captures/<name>"`` (external links are followed).  Ignored for
        SigMF and .npy.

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
    fmt = capture_format(path)
    if fmt == "sigmf":
        return _open_sigmf(path)
    if fmt == "npy":
        return _open_npy(path)
    return _open_hdf5(path, group)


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


def _h5_info(f, path, group):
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
        dtype = _check_dtype(ds.dtype, path=real_path, field=field)
        if ds.ndim != 1:
            raise InputError("samples must be a 1-D dataset (N,)", path=real_path, field=field,
                             value=ds.shape)
        if ds.shape[0] == 0:
            raise InputError("empty capture (0 samples)", path=real_path, field=field)
        attrs = g.attrs
        prefix = real_group.rstrip("/") + "@"
        fs, t0, wl, th, vpc = _check_attrs(lambda k: attrs.get(k), path=real_path, prefix=prefix)
        shift = _check_shift(attrs.get("frequency_shift_hz"), fs, path=real_path,
                             field=f"{prefix}frequency_shift_hz")
    except BaseException:
        for o in opened:
            o.close()
        raise
    info = CaptureInfo(path=str(real_path), group=real_group, format="hdf5",
                       n_samples=int(ds.shape[0]), sample_rate_hz=fs, start_time_s=t0,
                       wavelength_m=wl, beam_angle_deg=th, volts_per_count=vpc, dtype=dtype,
                       frequency_shift_hz=shift)
    return info, ds, opened


def _open_hdf5(path, group):
    f = open_h5_read(path)
    try:
        info, ds, opened = _h5_info(f, path, group)
    except BaseException:
        f.close()
        raise

    def closer():
        for o in opened:
            o.close()
        f.close()

    return CaptureReader(info, ds, closer)


class _ChunkMap:
    """Samples of a raw file, memory-mapped one chunk at a time.

    Each read maps just the requested range and copies it out, so the resident
    memory stays bounded by one chunk however long the file (a single mapping
    of the whole file would keep every page touched resident while open).
    """

    def __init__(self, path, dtype, offset, n, *, field):
        self.path, self.dtype, self.offset, self.n = Path(path), np.dtype(dtype), int(offset), n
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
            return np.empty(0, self.dtype)
        mm = np.memmap(self.path, dtype=self.dtype, mode="r",
                       offset=self.offset + start * self.dtype.itemsize, shape=(count,))
        out = np.array(mm)
        del mm
        return out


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


def _sigmf_probe(path):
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
        kind = "complex" if str(datatype).startswith("c") else "unsupported"
        raise InputError(f"{kind} SigMF datatype (expected real ri16_le or rf32_le)",
                         path=meta_path, field="core:datatype", value=datatype)
    nch = glob.get("core:num_channels", 1)
    if nch != 1:
        raise InputError("only single-channel recordings are supported", path=meta_path,
                         field="core:num_channels", value=nch)
    fs = glob.get("core:sample_rate")
    if fs is None:
        raise InputError("missing field", path=meta_path, field="core:sample_rate")

    def get(k):
        return fs if k == "sample_rate_hz" else glob.get(f"ldv:{k}")

    fs, t0, wl, th, vpc = _check_attrs(get, path=meta_path, prefix="ldv:")
    dataset = glob.get("core:dataset")
    if dataset:
        data_path = meta_path.parent / dataset
    if not data_path.exists():
        raise InputError("SigMF data file missing", path=data_path)
    caps = meta.get("captures") or [{}]
    offset = int(caps[0].get("core:header_bytes", 0) or 0)
    trailing = int(glob.get("core:trailing_bytes", 0) or 0)
    dt = _SIGMF_DTYPES[datatype]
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
    shift = _check_shift(glob.get("ldv:frequency_shift_hz"), fs, path=meta_path,
                         field="ldv:frequency_shift_hz")
    info = CaptureInfo(path=str(meta_path), group=None, format="sigmf", n_samples=int(n),
                       sample_rate_hz=fs, start_time_s=t0, wavelength_m=wl, beam_angle_deg=th,
                       volts_per_count=vpc, dtype=_check_dtype(dt, path=meta_path,
                                                               field="core:datatype"),
                       frequency_shift_hz=shift)
    return info, data_path, dt, offset


def _open_sigmf(path):
    info, data_path, dt, offset = _sigmf_probe(path)
    src = _ChunkMap(data_path, dt, offset, info.n_samples, field="samples")
    return CaptureReader(info, src, lambda: None)


def _npy_probe(path):
    npy_path, json_path = _npy_paths(path)
    if not npy_path.exists():
        raise InputError("no such file", path=npy_path)
    meta = _read_json(json_path, what="JSON sidecar of the .npy capture")
    try:
        arr = np.load(npy_path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError, EOFError) as e:
        msg = " ".join(str(e).split())[:160]
        raise InputError(f"not a readable .npy file (truncated or corrupt?): {msg}",
                         path=npy_path) from None
    dtype = _check_dtype(arr.dtype, path=npy_path, field="samples")
    if arr.ndim != 1:
        raise InputError("samples must be 1-D (N,)", path=npy_path, field="samples",
                         value=arr.shape)
    if arr.shape[0] == 0:
        raise InputError("empty capture (0 samples)", path=npy_path, field="samples")
    fs, t0, wl, th, vpc = _check_attrs(meta.get, path=json_path, prefix="")
    shift = _check_shift(meta.get("frequency_shift_hz"), fs, path=json_path,
                         field="frequency_shift_hz")
    info = CaptureInfo(path=str(npy_path), group=None, format="npy", n_samples=int(arr.shape[0]),
                       sample_rate_hz=fs, start_time_s=t0, wavelength_m=wl, beam_angle_deg=th,
                       volts_per_count=vpc, dtype=dtype, frequency_shift_hz=shift)
    return info, arr


def _open_npy(path):
    info, arr = _npy_probe(path)
    src = _ChunkMap(info.path, arr.dtype, arr.offset, info.n_samples, field="samples")
    del arr
    return CaptureReader(info, src, lambda: None)


# --- several captures of one drive ------------------------------------------------------------
def list_captures(path) -> list[CaptureInfo]:
    """Describe the captures of a drive/bench file, sorted by start time.

    Parameters
    ----------
    path : str or os.PathLike
        An HDF5 file with ``/ldv/captures/<name>`` groups (external links
        followed) or a ``/capture`` group; or a SigMF / .npy capture.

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
    fmt = capture_format(path)
    if fmt != "hdf5":
        with open_capture(path) as r:
            return [r.info]
    infos = []
    with open_h5_read(path) as f:
        if "ldv" in f and isinstance(f["ldv"], h5py.Group) and "captures" in f["ldv"]:
            caps = f["ldv/captures"]
            if not isinstance(caps, h5py.Group) or len(caps) == 0:
                raise InputError("no captures in the group", path=path, field="/ldv/captures")
            for name in caps:
                info, _, opened = _h5_info(f, path, f"/ldv/captures/{name}")
                for o in opened:
                    o.close()
                infos.append(info)
        elif "capture" in f:
            info, _, opened = _h5_info(f, path, "/capture")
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
        Output file: HDF5 (any name), ``NAME.sigmf-meta`` or ``NAME.npy``.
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
    format : {"hdf5", "sigmf", "npy"}, optional
        Default: from the file name (:func:`capture_format`).
    dtype : {"int16", "float32"}, optional
        Stored type (default: int16 if the first block is int16, else float32).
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
        self.format = format or capture_format(path)
        if self.format not in ("hdf5", "sigmf", "npy"):
            raise InputError("unknown capture format (hdf5, sigmf or npy)", field="format",
                             value=format)
        vals = {"sample_rate_hz": sample_rate_hz, "start_time_s": start_time_s,
                "wavelength_m": wavelength_m, "beam_angle_deg": beam_angle_deg,
                "volts_per_count": volts_per_count}
        fs, t0, wl, th, vpc = _check_attrs(vals.get, path=path, prefix="")
        self._attrs = {"sample_rate_hz": fs, "start_time_s": t0, "wavelength_m": wl,
                       "beam_angle_deg": th}
        if vpc is not None:
            self._attrs["volts_per_count"] = vpc
        if frequency_shift_hz is not None:
            self._attrs["frequency_shift_hz"] = _check_shift(
                frequency_shift_hz, fs, path=path, field="frequency_shift_hz")
        self._extra = dict(attrs or {})
        self.group = group
        if compression not in (None, "lzf", "gzip"):
            raise InputError("compression must be None, 'lzf' or 'gzip'", field="compression",
                             value=compression)
        self._compression = compression
        self._dtype = None if dtype is None else np.dtype(dtype)
        if self._dtype is not None:
            _check_dtype(self._dtype, path=path, field="dtype")
        self.n_samples = 0
        self.info = None
        self._stack = None
        self._started = False
        self.h5 = None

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
            else:
                npy_path, json_path = _npy_paths(self.path)
                self._json_tmp = self._stack.enter_context(atomic_path(json_path))
                npy_tmp = self._stack.enter_context(atomic_path(npy_path))
                self._fp = open(npy_tmp, "wb")
                self._stack.callback(self._fp.close)
                self._target = npy_path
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

    def _first_block(self, block):
        if self._dtype is None:
            self._dtype = np.dtype("int16") if block.dtype == np.int16 else np.dtype("float32")
        if self.format == "hdf5":
            g = self.h5.require_group(self.group)
            self._ds = g.create_dataset("adc", shape=(0,), maxshape=(None,), dtype=self._dtype,
                                        chunks=(_H5_CHUNK,), compression=self._compression)
            for k, v in {**self._attrs, **self._extra}.items():
                g.attrs[k] = v
        elif self.format == "npy":
            self._npy_header_len = len(self._npy_header(10 ** 15))
            self._fp.write(b"\0" * self._npy_header_len)

    def append(self, block):
        """Append samples (1-D; int16, or float values stored as float32).

        Parameters
        ----------
        block : array_like, shape (n,)
            Samples in the stored unit (counts for int16).
        """
        if self._stack is None:
            raise ValueError("use CaptureWriter as a context manager")
        block = np.asarray(block)
        if block.ndim != 1:
            raise InputError("capture blocks must be 1-D", field="adc", value=block.shape)
        if block.dtype.kind not in "iuf":
            raise InputError("samples must be real numbers", field="adc", value=str(block.dtype))
        if block.size == 0:
            return
        if not self._started:
            self._first_block(block)
            self._started = True
        if self._dtype == np.int16:
            if block.dtype != np.int16:
                if block.dtype.kind == "f" and not np.isfinite(block).all():
                    raise InputError("non-finite sample", field="adc")
                lo, hi = (block.min(), block.max())
                if lo < -32768 or hi > 32767:
                    raise InputError("sample outside the int16 range", field="adc",
                                     value=float(hi if hi > 32767 else lo))
                block = np.rint(block).astype(np.int16) if block.dtype.kind == "f" else \
                    block.astype(np.int16)
        else:
            block = block.astype(np.float32, copy=False)
            if not np.isfinite(block).all():
                k = int(np.flatnonzero(~np.isfinite(block))[0])
                raise InputError(f"non-finite sample at index {self.n_samples + k}", field="adc",
                                 value=float(block[k]))
        block = np.ascontiguousarray(block, dtype=self._dtype.newbyteorder("<")
                                     if self.format != "hdf5" else self._dtype)
        n0 = self.n_samples
        if self.format == "hdf5":
            self._ds.resize((n0 + block.size,))
            self._ds[n0:] = block
        else:
            buf = memoryview(block).cast("B")
            self._fp.write(buf)
            if self.format == "sigmf":
                self._hash.update(buf)
        self.n_samples = n0 + block.size

    def _npy_header(self, n, length=None):
        """A .npy (version 1.0) header for ``n`` samples, padded to ``length`` bytes."""
        d = {"descr": np.lib.format.dtype_to_descr(self._dtype.newbyteorder("<")),
             "fortran_order": False, "shape": (int(n),)}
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
            kind = "ri16_le" if self._dtype == np.int16 else "rf32_le"
            glob = {"core:datatype": kind, "core:sample_rate": a["sample_rate_hz"],
                    "core:num_channels": 1, "core:sha512": self._hash.hexdigest(),
                    "core:recorder": "ldv-workbench",
                    "core:description": "LDV photodetector capture (real samples)",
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
        else:
            head = self._npy_header(self.n_samples, self._npy_header_len)
            self._fp.seek(0)
            self._fp.write(head)
            self._fp.close()
            meta = {**a, "volts_per_count": a.get("volts_per_count")}
            meta.update({k: _jsonable(v) for k, v in self._extra.items()})
            with open(self._json_tmp, "w", encoding="utf-8") as fp:
                json.dump(meta, fp, indent=1)
                fp.write("\n")
        self.info = CaptureInfo(path=str(self._target),
                                group=self.group if self.format == "hdf5" else None,
                                format=self.format, n_samples=self.n_samples,
                                sample_rate_hz=a["sample_rate_hz"],
                                start_time_s=a["start_time_s"], wavelength_m=a["wavelength_m"],
                                beam_angle_deg=a["beam_angle_deg"],
                                volts_per_count=a.get("volts_per_count"),
                                dtype=str(self._dtype),
                                frequency_shift_hz=a.get("frequency_shift_hz", 0.0))


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v


def write_capture(path, adc, *, sample_rate_hz, start_time_s, wavelength_m, beam_angle_deg,
                  volts_per_count=None, format=None, group="/capture", attrs=None,
                  compression=None, block_samples=1 << 22,
                  frequency_shift_hz=None) -> CaptureInfo:
    """Write a whole capture atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Output file (see :class:`CaptureWriter`).
    adc : array_like, shape (n,)
        Samples: int16 counts, or float (stored as float32).
    sample_rate_hz, start_time_s, wavelength_m, beam_angle_deg, volts_per_count, format, group,
    attrs, compression, frequency_shift_hz
        As for :class:`CaptureWriter` (Hz, s, m, deg, V/count, Hz).
    block_samples : int, optional
        Samples per write.

    Returns
    -------
    CaptureInfo
        Description of the written capture.
    """
    adc = np.asarray(adc)
    if adc.ndim != 1:
        raise InputError("samples must be 1-D (N,)", field="adc", value=adc.shape)
    if adc.size == 0:
        raise InputError("empty capture (0 samples)", path=path, field="adc")
    with CaptureWriter(path, sample_rate_hz=sample_rate_hz, start_time_s=start_time_s,
                       wavelength_m=wavelength_m, beam_angle_deg=beam_angle_deg,
                       volts_per_count=volts_per_count, format=format, group=group,
                       attrs=attrs, compression=compression,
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
    if adc.ndim != 1 or adc.size == 0:
        raise InputError("samples must be a non-empty 1-D array", field="adc", value=adc.shape)
    if adc.dtype != np.int16:
        adc = adc.astype(np.float32)
        if not np.isfinite(adc).all():
            raise InputError("non-finite sample", field="adc")
    h5group.create_dataset("adc", data=adc, maxshape=(None,),
                           chunks=(min(_H5_CHUNK, adc.size),))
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
