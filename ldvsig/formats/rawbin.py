"""Raw binary captures: bare samples after an optional header, described by flags or a sidecar.

A raw file holds nothing but samples (after ``offset_bytes`` of header), so
its layout comes from :class:`ldvsig.capture.CaptureOptions` (``--dtype``,
``--byte-order``, ``--offset``, ``--sample-rate``, ...) or from a JSON sidecar
``NAME.bin.json`` (or ``NAME.json``) beside ``NAME.bin`` (keys as the HDF5 attributes, plus
``dtype``, ``byte_order`` and ``offset_bytes``), which the project writes.
Sample types: :data:`ldvsig.capture.SAMPLE_TYPES` names (``ci16`` = interleaved
int16 I/Q pairs, ``complex64`` = interleaved float32 I/Q) or NumPy spellings
(``"<i2"``, ``"f4"``, ``"int16"``).  The file is read in chunks through short
memory maps (bounded memory).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from . import read_sidecar, sidecar_path, write_json

__all__ = ["open_reader", "Sink", "parse_dtype"]


def parse_dtype(spec, *, path=None, field="--dtype"):
    """A :data:`~ldvsig.capture.SAMPLE_TYPES` name and byte order from ``spec``.

    Returns
    -------
    (str, str or None)
        Sample type name and the byte order the spelling states (``"little"``,
        ``"big"``) or None.
    """
    from ..capture import _PAIR_BASE, SAMPLE_TYPES, sample_type

    s = str(spec).strip()
    if s.lower() in SAMPLE_TYPES:
        return s.lower(), None
    try:
        dt = np.dtype(s)
    except TypeError:
        raise InputError(f"unknown sample type (one of {', '.join(SAMPLE_TYPES)}, or a NumPy "
                         "spelling such as <i2)", path=path, field=field, value=spec) from None
    name = sample_type(dt, (1,), path=path, field=field)
    order = {"<": "little", ">": "big"}.get(dt.byteorder)
    assert name not in _PAIR_BASE
    return name, order


def open_reader(path, options):
    """Open a raw binary capture (see the module docstring)."""
    from ..capture import (
        CaptureInfo,
        CaptureReader,
        _ChunkMap,
        resolve_metadata,
        storage_dtype,
    )

    p = Path(path)
    if not p.exists():
        raise InputError("no such file", path=p)
    if p.is_dir():
        raise InputError("is a folder, not a capture file", path=p)
    side = read_sidecar(p)
    side_path = sidecar_path(p, existing=True)
    spec = options.dtype if options.dtype is not None else side.get("dtype")
    if spec is None:
        raise InputError("missing sample type of a raw file; give it with --dtype (int8, int16, "
                         "int32, float32, float64, complex64, ci16, ...)", path=p, field="dtype")
    name, order = parse_dtype(spec, path=side_path if options.dtype is None else p,
                              field="dtype" if options.dtype is None else "--dtype")
    order = options.byte_order or order or side.get("byte_order") or "little"
    if order not in ("little", "big"):
        raise InputError("byte order must be little or big", path=side_path, field="byte_order",
                         value=order)
    offset = options.offset_bytes if options.offset_bytes is not None else \
        side.get("offset_bytes", 0)
    if isinstance(offset, bool) or not isinstance(offset, int) or offset < 0:
        raise InputError("header size must be a whole number of bytes >= 0", path=side_path,
                         field="offset_bytes", value=offset)
    sdt = storage_dtype(name)
    sdt = np.dtype((sdt.base.newbyteorder("<" if order == "little" else ">"), sdt.shape)) \
        if sdt.shape else sdt.newbyteorder("<" if order == "little" else ">")
    size = p.stat().st_size
    nbytes = size - offset
    if nbytes <= 0:
        raise InputError(f"no samples after the {offset}-byte header (file holds {size} B)",
                         path=p, field="--offset", value=offset)
    if nbytes % sdt.itemsize:
        raise InputError(f"{nbytes} B after the header is not a whole number of {name} "
                         f"samples ({sdt.itemsize} B each): wrong --dtype or --offset?",
                         path=p, field="--dtype", value=name)
    n = nbytes // sdt.itemsize
    stated = side.get("n_samples")
    if options.dtype is None and stated is not None and stated != n:
        raise InputError(f"file holds {n} samples, the sidecar states {stated} (truncated?)",
                         path=p, field="n_samples", value=n)
    meta = resolve_metadata(side.get, options, path=side_path if side else p,
                            field_of=lambda k: k, iq=name.startswith("c"))
    info = CaptureInfo(path=str(p), group=None, format="bin", n_samples=int(n), dtype=name,
                       **meta)
    return CaptureReader(info, _ChunkMap(p, sdt, offset, int(n), field="samples"), lambda: None)


class Sink:
    """Writes little-endian raw samples and the JSON sidecar ``NAME.json``."""

    def __init__(self, path, stack):
        from ..atomic import atomic_path

        self.target = Path(path)
        self._json_tmp = stack.enter_context(atomic_path(sidecar_path(path)))
        tmp = stack.enter_context(atomic_path(self.target))
        self._fp = open(tmp, "wb")
        stack.callback(self._fp.close)

    def start(self, dtype_name, meta):
        self._meta = {**meta, "dtype": dtype_name, "byte_order": "little", "offset_bytes": 0,
                      "format": "raw binary samples (ldv-workbench)"}

    def write(self, block):
        block = np.ascontiguousarray(block, dtype=block.dtype.newbyteorder("<"))
        self._fp.write(memoryview(block).cast("B"))

    def finish(self, n_samples):
        self._fp.close()
        write_json(self._json_tmp, {**self._meta, "n_samples": int(n_samples)})
