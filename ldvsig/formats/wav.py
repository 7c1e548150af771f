"""WAV captures: PCM (8, 16, 32 bit) or IEEE float (32, 64 bit), one or more channels.

Reading: :func:`scipy.io.wavfile.read` (``mmap=True``) validates the RIFF
structure and locates the sample data; the samples are then read in chunks
through short memory maps (bounded memory).  The header's sample rate is an
integer number of Hz; a project-written file states the exact one.  With
several channels, ``--channel N`` picks one (1-based) and ``--iq`` takes
channels N and N+1 as in-phase and quadrature parts (the SDR convention of
stereo I/Q recordings).  8-bit WAV is offset binary (uint8, 128 = zero).

Writing: a RIFF/WAVE file (``fmt`` chunk: PCM, or IEEE float for float
samples) streamed block by block, with the LDV metadata as JSON in an
``ldvj`` chunk after the data (other readers skip unknown chunks).  I/Q
samples are written as two channels; int8 as offset-binary 8 bit, uint16 as
32-bit PCM (both read back as the original type through the metadata).
A WAV data chunk holds at most 4 GiB.
"""

from __future__ import annotations

import json
import struct
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputError
from . import wrap_errors

__all__ = ["open_reader", "Sink", "read_ldv_chunk"]

_CHUNK_ID = b"ldvj"


def read_ldv_chunk(path):
    """The JSON metadata of a project-written WAV (the ``ldvj`` chunk), or {}."""
    with open(path, "rb") as fp:
        head = fp.read(12)
        if len(head) < 12 or head[:4] != b"RIFF" or head[8:12] != b"WAVE":
            return {}
        while True:
            ch = fp.read(8)
            if len(ch) < 8:
                return {}
            cid, size = ch[:4], struct.unpack("<I", ch[4:])[0]
            if cid == _CHUNK_ID:
                raw = fp.read(size)
                if len(raw) < size:
                    raise InputError("truncated ldvj metadata chunk", path=path, field="ldvj")
                try:
                    meta = json.loads(raw.decode("utf-8"))
                except (UnicodeDecodeError, json.JSONDecodeError) as e:
                    raise InputError(f"ldvj chunk is not valid JSON ({e})", path=path,
                                     field="ldvj") from None
                if not isinstance(meta, dict):
                    raise InputError("ldvj chunk must hold a JSON object", path=path,
                                     field="ldvj")
                return meta
            fp.seek(size + (size & 1), 1)


class _Channels:
    """Samples of chosen channels of interleaved WAV frames, read in short memory maps."""

    def __init__(self, path, base, nch, offset, n, cols, convert, field):
        from ..capture import _ChunkMap

        self._map = _ChunkMap(path, np.dtype((base, (nch,))) if nch > 1 else base, offset, n,
                              field=field)
        self._cols, self._convert, self.field = cols, convert, field
        self._nch = nch

    def __getitem__(self, sl):
        raw = self._map[sl]
        if self._nch > 1:
            raw = raw[:, self._cols] if len(self._cols) > 1 else raw[:, self._cols[0]]
        return self._convert(raw)


def _select(nch, options, stated_iq, path):
    """Channel columns to read: [c] for a real capture, [c, c+1] for I/Q."""
    iq = options.iq or stated_iq
    if options.channel is not None:
        try:
            c = int(options.channel) - 1
        except ValueError:
            raise InputError("a WAV channel is a number 1..channels", path=path,
                             field="--channel", value=options.channel) from None
    else:
        c = 0
    need = 2 if iq else 1
    if not 0 <= c <= nch - need:
        raise InputError(f"the file has {nch} channel(s)" + (" (I/Q takes two)" if iq else ""),
                         path=path, field="--channel", value=c + 1)
    if nch > need and options.channel is None and not stated_iq:
        raise InputError(f"the file has {nch} channels: give --channel N (1..{nch}), or --iq "
                         "for I/Q pairs", path=path, field="channels", value=nch)
    return list(range(c, c + need)), iq


def _identity(a):
    return a


def open_reader(path, options):
    """Open a WAV capture (see the module docstring)."""
    from scipy.io import wavfile

    from ..capture import CaptureInfo, CaptureReader, resolve_metadata, sample_type

    p = Path(path)
    if not p.exists():
        raise InputError("no such file", path=p)
    if p.is_dir():
        raise InputError("is a folder, not a WAV file", path=p)
    with wrap_errors(p, "WAV file"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # unknown chunks (ours: ldvj) only warn
            rate, data = wavfile.read(p, mmap=True)
        if not isinstance(data, np.memmap):
            raise InputError("WAV data could not be mapped", path=p)
        offset = int(data.offset)
        shape, base = data.shape, data.dtype
        del data
        meta = read_ldv_chunk(p)
    n = int(shape[0])
    nch = 1 if len(shape) == 1 else int(shape[1])
    if n == 0:
        raise InputError("empty capture (0 samples)", path=p, field="data")
    stated = meta.get("dtype")
    stated_iq = isinstance(stated, str) and stated.startswith("c")
    cols, iq = _select(nch, options, stated_iq, p)
    stored = sample_type(base, (n, 2) if iq else (n,), path=p, field="fmt")
    convert = _identity
    if isinstance(stated, str) and stated != stored:
        name, convert = _restore(stated, stored, p)
    elif iq and stored == "cf32":
        name, convert = "complex64", _complex(np.complex64)
    elif iq and stored == "cf64":
        name, convert = "complex128", _complex(np.complex128)
    else:
        name = stored
    get = {**meta, "sample_rate_hz": meta.get("sample_rate_hz", float(rate))}.get
    md = resolve_metadata(get, options, path=p, iq=name.startswith("c"),
                          field_of=lambda k: "fmt:sample_rate" if k == "sample_rate_hz"
                          else f"ldvj:{k}")
    info = CaptureInfo(path=str(p), group=None, format="wav", n_samples=n, dtype=name, **md)
    src = _Channels(p, base, nch, offset, n, cols, convert, field="data")
    return CaptureReader(info, src, lambda: None)


def _complex(cdt):
    def conv(a):
        return np.ascontiguousarray(a).view(cdt)[:, 0]
    return conv


def _restore(stated, stored, path):
    """Undo the writer's promotions: the stated type from the stored one."""
    table = {("int8", "uint8"): (lambda a: (a.astype(np.int16) - 128).astype(np.int8)),
             ("ci8", "ci16"): None,
             ("uint16", "int32"): (lambda a: a.astype(np.uint16)),
             ("complex64", "cf32"): _complex(np.complex64),
             ("complex128", "cf64"): _complex(np.complex128)}
    if (stated, stored) == ("ci8", "ci16"):
        return stated, (lambda a: a.astype(np.int8))
    fn = table.get((stated, stored))
    if fn is None:
        raise InputError(f"stated sample type does not match the WAV data ({stored})",
                         path=path, field="ldvj:dtype", value=stated)
    return stated, fn


# --- writing ---------------------------------------------------------------------------------
_STORE = {"uint8": "uint8", "int8": "uint8", "int16": "int16", "uint16": "int32",
          "int32": "int32", "float32": "float32", "float64": "float64",
          "complex64": "float32", "complex128": "float64", "ci8": "int16", "ci16": "int16",
          "ci32": "int32", "cf32": "float32", "cf64": "float64"}


class Sink:
    """Streams a RIFF/WAVE file; the metadata goes into an ``ldvj`` chunk after the data."""

    def __init__(self, path, stack):
        from ..atomic import atomic_path

        self.target = Path(path)
        tmp = stack.enter_context(atomic_path(self.target))
        self._fp = open(tmp, "wb")
        stack.callback(self._fp.close)
        self._bytes = 0

    def start(self, dtype_name, meta):
        self._name = dtype_name
        self._store = np.dtype(_STORE[dtype_name]).newbyteorder("<")
        self._nch = 2 if dtype_name.startswith("c") else 1
        self._meta = meta
        fs = meta["sample_rate_hz"]
        rate = int(min(max(round(fs), 1), 2 ** 32 - 1))
        width = self._store.itemsize
        tag = 3 if self._store.kind == "f" else 1
        fmt = struct.pack("<HHIIHH", tag, self._nch, rate, rate * width * self._nch % 2 ** 32,
                          width * self._nch, 8 * width)
        self._fp.write(b"RIFF\0\0\0\0WAVE" + b"fmt " + struct.pack("<I", len(fmt)) + fmt)
        self._data_at = self._fp.tell()
        self._fp.write(b"data\0\0\0\0")

    def write(self, block):
        if block.dtype.kind == "c":
            block = np.stack([block.real, block.imag], axis=-1)
        if self._name == "int8":
            block = (block.astype(np.int16) + 128)
        out = np.ascontiguousarray(block, dtype=self._store)
        self._bytes += out.nbytes
        if self._bytes > 2 ** 32 - 1024:
            raise InputError("a WAV file holds at most 4 GiB of samples: write .h5, .bin or "
                             ".sigmf-meta", path=self.target, field="data")
        self._fp.write(memoryview(out).cast("B"))

    def finish(self, n_samples):
        fp = self._fp
        if self._bytes & 1:
            fp.write(b"\0")
        body = json.dumps({k: _plain(v) for k, v in self._meta.items()}).encode("utf-8")
        fp.write(_CHUNK_ID + struct.pack("<I", len(body)) + body + (b"\0" if len(body) & 1
                                                                      else b""))
        end = fp.tell()
        fp.seek(self._data_at + 4)
        fp.write(struct.pack("<I", self._bytes))
        fp.seek(4)
        fp.write(struct.pack("<I", end - 8))
        fp.close()


def _plain(v):
    if hasattr(v, "item"):
        return v.item()
    if isinstance(v, float) and v != v:
        return None
    return v
