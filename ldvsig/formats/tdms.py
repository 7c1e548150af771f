"""NI TDMS captures (LabVIEW, NI DAQ and digitiser files), through ``nptdms`` (optional extra).

Reading: ``nptdms.TdmsFile.open`` (streaming: the file stays open, channel
slices are read on demand).  The signal is the only channel, or the one
``--channel`` names (``"group/channel"``, ``"channel"`` or a 1-based number
in file order); ``--iq`` takes that channel and the next as I and Q.  The
sample interval is the channel's NI waveform property ``wf_increment``
(seconds), the start time ``wf_start_offset`` (s); LDV metadata are
properties ``ldv:wavelength_m`` etc. on the channel, its group or the file
(the nearest wins).  Scaled channels (NI scaling properties) are read in
their scaled unit as float64.

Writing: group ``capture`` with channel ``adc`` (I/Q: channels ``I`` and
``Q``), one TDMS segment per block, ``wf_increment`` / ``wf_start_offset``
and the ``ldv:`` properties in the first segment.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np

from ..errors import InputError
from . import wrap_errors

__all__ = ["open_reader", "Sink"]

_EXTRA = "tdms"


def _nptdms():
    try:
        import nptdms
    except ImportError:
        raise InputError("reading and writing TDMS needs the nptdms package: pip install "
                         f"'ldv-workbench[{_EXTRA}]'", field="--format", value="tdms") from None
    return nptdms


class _Source:
    """Slices of one channel (or an I/Q pair of channels) of an open TDMS file."""

    def __init__(self, chans, field, lock, convert):
        self._chans, self.field, self._lock, self._convert = chans, field, lock, convert

    def __getitem__(self, sl):
        with self._lock:
            parts = [np.asarray(c[sl]) for c in self._chans]
        if len(parts) == 1:
            return self._convert(parts[0])
        return self._convert(np.stack(parts, axis=-1))


def _pick(chans, options, stated_iq, path):
    names = [f"{g}/{c.name}" for g, c in chans]
    iq = options.iq or stated_iq
    if options.channel is not None:
        want = str(options.channel)
        idx = None
        if want.isdigit():
            idx = int(want) - 1
        else:
            for k, (g, c) in enumerate(chans):
                if want in (f"{g}/{c.name}", c.name):
                    idx = k
                    break
        if idx is None or not 0 <= idx < len(chans):
            raise InputError(f"no such channel (channels: {', '.join(names)[:120]})", path=path,
                             field="--channel", value=want)
    elif stated_iq:
        idx = next((k for k, (_g, c) in enumerate(chans) if c.name == "I"), 0)
    else:
        idx = 0
        if len(chans) > (2 if iq else 1):
            raise InputError(f"{len(chans)} channels: give --channel (one of "
                             f"{', '.join(names)[:120]})", path=path, field="channels",
                             value=len(chans))
    take = [idx, idx + 1] if iq else [idx]
    if take[-1] >= len(chans):
        raise InputError("I/Q needs two channels (I, then Q)", path=path, field="--channel",
                         value=names[idx])
    return [chans[k] for k in take], iq


def _identity(a):
    return a


def open_reader(path, options):
    """Open a TDMS capture (see the module docstring)."""
    from ..capture import CaptureInfo, CaptureReader, resolve_metadata, sample_type

    p = Path(path)
    if not p.exists():
        raise InputError("no such file", path=p)
    if p.is_dir():
        raise InputError("is a folder, not a TDMS file", path=p)
    nptdms = _nptdms()
    with wrap_errors(p, "TDMS file"):
        f = nptdms.TdmsFile.open(p)
    try:
        with wrap_errors(p, "TDMS file"):
            chans = [(g.name, c) for g in f.groups() for c in g.channels()]
            if not chans:
                raise InputError("no channels", path=p, field="channels")
            root = dict(f.properties)
            first_props = {**root}
            stated = None
            for g in f.groups():
                for c in g.channels():
                    stated = stated or c.properties.get("ldv:dtype") or \
                        g.properties.get("ldv:dtype")
            stated = stated or root.get("ldv:dtype")
            stated_iq = isinstance(stated, str) and stated.startswith("c")
            picked, iq = _pick(chans, options, stated_iq, p)
            gname, chan = picked[0]
            group = f[gname]
            props = {**first_props, **dict(group.properties), **dict(chan.properties)}
            n = len(chan)
            for _g, c in picked[1:]:
                if len(c) != n:
                    raise InputError(f"I and Q channels differ in length ({n})", path=p,
                                     field=f"{_g}/{c.name}", value=len(c))
            if n == 0:
                raise InputError("empty capture (0 samples)", path=p, field=f"{gname}/"
                                 f"{chan.name}")
            dt = np.dtype(chan.dtype)
            stored = sample_type(dt, (n, 2) if iq else (n,), path=p,
                                 field=f"{gname}/{chan.name}")
            convert = _identity
            name = stored
            if iq and stored in ("cf32", "cf64") and stated in ("complex64", "complex128",
                                                                None):
                cdt = np.complex64 if stored == "cf32" else np.complex128
                name = "complex64" if stored == "cf32" else "complex128"

                def convert(a, cdt=cdt):
                    return np.ascontiguousarray(a).view(cdt)[:, 0]

            def get(k):
                if f"ldv:{k}" in props:
                    return props[f"ldv:{k}"]
                if k == "sample_rate_hz" and props.get("wf_increment"):
                    return 1.0 / float(props["wf_increment"])
                if k == "start_time_s" and "wf_start_offset" in props:
                    return props["wf_start_offset"]
                return None

            def field_of(k):
                if k == "sample_rate_hz" and f"ldv:{k}" not in props:
                    return "wf_increment"
                if k == "start_time_s" and f"ldv:{k}" not in props:
                    return "wf_start_offset"
                return f"ldv:{k}"

            md = resolve_metadata(get, options, path=p, field_of=field_of,
                                  iq=name.startswith("c"))
    except BaseException:
        f.close()
        raise
    info = CaptureInfo(path=str(p), group=None, format="tdms", n_samples=int(n), dtype=name,
                       **md)
    src = _Source([c for _g, c in picked], f"{gname}/{chan.name}", threading.Lock(), convert)
    return CaptureReader(info, src, f.close)


class Sink:
    """Writes group ``capture``, channel ``adc`` (or ``I`` and ``Q``), a segment per block."""

    def __init__(self, path, stack):
        from ..atomic import atomic_path

        self._nptdms = _nptdms()
        self.target = Path(path)
        tmp = stack.enter_context(atomic_path(self.target))
        self._fp = open(tmp, "wb")
        stack.callback(self._fp.close)
        self._w = self._nptdms.TdmsWriter(self._fp)
        self._w.open()
        stack.callback(self._w.close)
        self._first = True

    def start(self, dtype_name, meta):
        self._iq = dtype_name.startswith("c")
        self._props = {f"ldv:{k}": _plain(v) for k, v in meta.items() if v is not None}
        self._props["ldv:dtype"] = dtype_name
        self._props["wf_increment"] = 1.0 / float(meta["sample_rate_hz"])
        self._props["wf_start_offset"] = float(meta["start_time_s"])

    def write(self, block):
        T = self._nptdms
        if self._iq:
            if block.dtype.kind == "c":
                parts = {"I": np.ascontiguousarray(block.real),
                         "Q": np.ascontiguousarray(block.imag)}
            else:
                parts = {"I": np.ascontiguousarray(block[:, 0]),
                         "Q": np.ascontiguousarray(block[:, 1])}
        else:
            parts = {"adc": np.ascontiguousarray(block)}
        objs = []
        if self._first:
            objs += [T.RootObject({"name": "ldv-workbench capture"}),
                     T.GroupObject("capture", {})]
        for name, data in parts.items():
            objs.append(T.ChannelObject("capture", name, data,
                                        properties=self._props if self._first else None))
        self._w.write_segment(objs)
        self._first = False

    def finish(self, n_samples):
        self._w.close()
        self._fp.close()


def _plain(v):
    if hasattr(v, "item"):
        return v.item()
    if isinstance(v, bool):
        return int(v)
    return v
