"""Oscilloscope and digitiser text exports: CSV / TSV with time and voltage columns.

What the reader understands
---------------------------
The header lines before the samples, as the common vendors write them:

* key/value lines (``Sample Interval,4e-09``, ``Record Length,10000``,
  ``Horizontal Units,s``; Tektronix MSO/DPO), also beside the first samples
  in the columns to the left (older Tektronix spreadsheet CSV, whose samples
  sit in columns 4-5 of every row, header rows included);
* a names row and a units row (``x-axis,1`` / ``second,Volt``, Keysight /
  Agilent InfiniiVision; ``Time,Channel A`` / ``(us),(mV)``, PicoScope);
* names over values (``X,CH1,Start,Increment`` / ``Sequence,Volt,-6e-3,1e-5``,
  Rigol, whose first column is the sample index: time = Start + X Increment);
* LeCroy's ``Segments,1,SegmentSize,10002`` lines and ``Time,Ampl`` names;
* units in a column's name (``Time (s)``, ``CH1 [mV]``).

Delimiter: comma, tab (TSV) or semicolon, with the decimal comma of European
locales (``0,5E-06;1,25``) where the rows say so.  The sample interval comes from
the header (``Sample Interval``, ``XInc``, ``Increment``, ``Delta t``, or a
``Sample Rate``) or else from the time column ((t_last - t_first) / (N - 1));
the start time from the time column's first value (or Start + index), all
overridable by flags.  Time units s, ms, us, ns, ps; voltage units V, mV,
uV, kV (other units: the values are taken as they are).  With several signal
columns ``--channel`` picks one (its name, or a 1-based number); ``--iq``
takes the chosen one and the next as I and Q.

The file is scanned once when opened (counting rows and keeping the byte
offset of every 65536th), then read in chunks of rows on demand: bounded
memory however long the file.  A time column that does not follow the
sample interval (within half a sample plus the print precision) is an error
naming the row.

Writing
-------
``ldv:`` key/value header lines (every metadata field, ``ldv:dtype``), then
``Time (s),Voltage (V)`` (I/Q: ``Time (s),I (V),Q (V)``) and one row per
sample with shortest round-trip decimal numbers; volts are counts times
``volts_per_count``, and a reader of a project-written file restores the
counts of integer captures exactly.
"""

from __future__ import annotations

import io
import math
import re
from pathlib import Path

import numpy as np

from ..errors import InputError
from . import wrap_errors

__all__ = ["open_reader", "Sink", "TIME_UNITS", "VOLT_UNITS"]

#: Time units (to seconds) and voltage units (to volts) the reader knows.
TIME_UNITS = {"s": 1.0, "sec": 1.0, "secs": 1.0, "second": 1.0, "seconds": 1.0,
              "ms": 1e-3, "us": 1e-6, "\u00b5s": 1e-6, "\u03bcs": 1e-6, "ns": 1e-9,
              "ps": 1e-12}
VOLT_UNITS = {"v": 1.0, "volt": 1.0, "volts": 1.0, "mv": 1e-3, "uv": 1e-6, "\u00b5v": 1e-6,
              "\u03bcv": 1e-6, "kv": 1e3}
_INDEX_UNITS = ("sequence", "index", "points", "pts", "samples", "sample")
_INDEX_NAMES = ("x", "index", "sample", "sequence", "point", "no.", "n", "#", "nr", "no")
_TIME_NAMES = ("time", "t", "x-axis", "second", "seconds", "sec", "s", "zeit", "temps")
_INTERVAL_KEYS = ("ldv:sample_interval_s", "sample interval", "sampleinterval", "xinc",
                  "x increment", "x_increment", "increment", "delta t", "delta_t", "dt",
                  "delta x", "delta_x", "horizontal resolution", "time interval")
_RATE_KEYS = ("sample rate", "sampling rate", "samplerate", "sample rate (hz)",
              "sampling rate (hz)")
_START_KEYS = ("start", "xorg", "x origin", "x_origin", "horizontal offset (start)")
_INDEX_STEP = 1 << 16  # rows between stored byte offsets
_DEC_COMMA = re.compile(r"[-+]?\d+,\d*([eE][-+]?\d+)?")
_HEAD_BYTES = 1 << 16
_PARSE_ROWS = 1 << 17  # rows parsed at a time
_MAX_HEADER_ROWS = 400


def _num(s):
    """float(s) for a finite decimal number string, else None."""
    s = s.strip()
    if not s or len(s) > 40:
        return None
    try:
        x = float(s)
    except ValueError:
        return None
    return x if math.isfinite(x) else None


def _fields(line, delim):
    return [f.strip().strip('"').strip() for f in line.rstrip("\r").split(delim)]


def _unit_of(text):
    """The unit in ``text``: ``"(us)"``, ``"[mV]"``, ``"Time (s)"`` or a bare unit word."""
    t = text.strip()
    m = re.search(r"[\(\[]\s*([^\)\]]*?)\s*[\)\]]\s*$", t)
    if m:
        return m.group(1)
    return t


def _is_unit(text):
    u = _unit_of(text).lower()
    return (text.strip().startswith(("(", "[")) or u in TIME_UNITS or u in VOLT_UNITS
            or u in _INDEX_UNITS)


def _delimiter(lines):
    """Tab, semicolon or comma: the one that splits the last lines into several numbers."""
    tail = [ln for ln in lines[-20:] if ln.strip()]
    for d in ("\t", ";", ","):
        hits = sum(1 for r in tail if sum(_num(f) is not None for f in r.split(d)) >= 2)
        if tail and hits >= max(1, len(tail) // 2):
            return d
    return ","


def _probe(path, options):
    """Parse the header; return the layout dict (see :func:`open_reader`)."""
    p = Path(path)
    size = p.stat().st_size
    if size == 0:
        raise InputError("empty file", path=p)
    with open(p, "rb") as fp:
        head = fp.read(min(size, _HEAD_BYTES))
    if b"\0" in head:
        raise InputError("not a text file (holds NUL bytes); binary captures need --format "
                         "(bin, wav, tdms, npy, h5, sigmf)", path=p)
    enc = "utf-8"
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError as e:
        if e.start < len(head) - 4:
            enc = "latin-1"
            text = head.decode("latin-1")
        else:  # a multi-byte character cut by the head's end
            text = head[:e.start].decode("utf-8")
    bom = 3 if head.startswith(b"\xef\xbb\xbf") else 0
    text = text.lstrip("\ufeff")
    raw_lines = text.split("\n")
    if len(head) < size:
        raw_lines = raw_lines[:-1]  # the last line may be cut by the head's end
    # byte offset of each line
    offsets, pos = [], bom
    for ln in raw_lines:
        offsets.append(pos)
        pos += len(ln.encode(enc)) + 1
    # decimal commas (European locales: "1,5E-03;0,0123"): semicolon-separated numbers
    # with commas -> read with the comma as the decimal point
    tail = [ln for ln in raw_lines[:_MAX_HEADER_ROWS][-20:] if ln.strip()]
    comma = bool(tail) and sum(1 for ln in tail if ";" in ln and _DEC_COMMA.fullmatch(
        ln.split(";")[0].strip())) >= max(1, len(tail) // 2)
    if comma:
        raw_lines = [ln.replace(",", ".") for ln in raw_lines]
    delim = "\t" if p.suffix.lower() == ".tsv" else _delimiter(raw_lines[:_MAX_HEADER_ROWS])
    rows = [_fields(ln, delim) for ln in raw_lines[:_MAX_HEADER_ROWS + 50]]

    def pure(r):
        nums = [i for i, f in enumerate(r) if _num(f) is not None]
        texts = [i for i, f in enumerate(r) if f and _num(f) is None]
        return nums if nums and not texts else None

    r0 = None
    for k, r in enumerate(rows[:_MAX_HEADER_ROWS]):
        cols = pure(r)
        if cols is None:
            continue
        nxt = [pure(x) for x in rows[k + 1:k + 4] if any(x)]
        if all(c is not None and c[:len(cols)] == cols for c in nxt):
            r0 = k
            break
    if r0 is None:
        raise InputError(f"no rows of numbers found in the first {_MAX_HEADER_ROWS} lines "
                         "(a CSV/TSV capture holds time and voltage columns)", path=p)
    data_cols = pure(rows[r0])
    # older Tektronix: header rows carry samples in the data columns too
    width = len(rows[r0])
    while r0 > 0 and min(data_cols) > 0 and len(rows[r0 - 1]) == width and all(
            _num(rows[r0 - 1][c]) is not None for c in data_cols):
        r0 -= 1
    header = rows[:r0]
    kv = {}
    for r in header:
        for i in range(0, len(r) - 1):
            if r[i] and _num(r[i]) is None and (i == 0 or not r[i - 1] or i % 2 == 0):
                key = r[i].lower().rstrip(":").strip()
                if key and key not in kv:
                    kv[key] = r[i + 1]
    for a, b in zip(header, header[1:], strict=False):  # names over values (Rigol)
        if a and all(f and _num(f) is None for f in a if f) and any(_num(f) is not None
                                                                      for f in b):
            for name, val in zip(a, b, strict=False):
                if name and _num(val) is not None:
                    kv[name.lower().rstrip(":")] = val
    nonblank = [r for r in header if any(r)]
    names, units = None, None
    if nonblank:
        last = nonblank[-1]
        at = [last[c] if c < len(last) else "" for c in data_cols]
        if all(f and _is_unit(f) for f in at) and len(nonblank) > 1:
            prev = nonblank[-2]
            pn = [prev[c] if c < len(prev) else "" for c in data_cols]
            if all(f and _num(f) is None for f in pn) or all(f for f in pn):
                names, units = pn, [_unit_of(f) for f in at]
        if names is None and all(f and _num(f) is None for f in at):
            names = at
            units = [_unit_of(f) if re.search(r"[\(\[]", f) else "" for f in at]
    generic = names is None
    if names is None:
        names = [f"column {c + 1}" for c in data_cols]
        units = [""] * len(data_cols)
    return {"generic_names": generic, "path": p, "size": size, "delim": delim,
            "data_start": offsets[r0],
            "data_cols": data_cols, "names": names, "units": units, "kv": kv,
            "first_rows": rows[r0:r0 + 3], "decimal_comma": comma}


def _time_unit(unit, path, field):
    u = unit.strip().lower()
    if u in TIME_UNITS:
        return TIME_UNITS[u]
    if not u:
        return 1.0
    raise InputError("unknown time unit", path=path, field=field, value=unit)


def _volt_scale(unit):
    return VOLT_UNITS.get(unit.strip().lower(), 1.0)


class _Rows:
    """Random access to the sample rows of a text capture (sparse row index, chunked parse)."""

    def __init__(self, lay, *, usecols, time_col, t0, dt, restore, field):
        self.lay, self.usecols, self.time_col = lay, usecols, time_col
        self.t0, self.dt, self.restore, self.field = t0, dt, restore, field
        self.check_time = time_col is not None
        self.path = lay["path"]
        self.index, self.n, self.avg = _scan(self.path, lay["data_start"])

    def _lines(self, a, count):
        k = a // _INDEX_STEP
        skip = a - k * _INDEX_STEP
        want = skip + count
        out = []
        with open(self.path, "rb") as fp:
            fp.seek(self.index[k])
            tail = b""
            while len(out) < want:
                chunk = fp.read(max(int(self.avg * (want - len(out)) * 1.1) + 4096, 1 << 16))
                if not chunk:
                    if tail.strip():
                        out.append(tail)
                    break
                parts = (tail + chunk).split(b"\n")
                tail = parts.pop()
                out.extend(parts)
        return out[skip:want]

    def __getitem__(self, sl):
        start, stop, _ = sl.indices(self.n)
        count = max(stop - start, 0)
        ncol = len(self.usecols)
        if count == 0:
            return np.empty((0, ncol - (self.time_col is not None)))
        if count > _PARSE_ROWS:  # parse in pieces: the text of a piece bounds the memory
            return np.concatenate([self[a:min(a + _PARSE_ROWS, stop)]
                                   for a in range(start, stop, _PARSE_ROWS)])
        lines = self._lines(start, count)
        if len(lines) < count:
            raise InputError(f"file ends at row {start + len(lines)} of {self.n}", path=self.path,
                             field=self.field)
        try:
            txt = b"\n".join(lines).decode("utf-8", errors="replace")
            if self.lay.get("decimal_comma"):
                txt = txt.replace(",", ".")
            arr = np.loadtxt(io.StringIO(txt), delimiter=self.lay["delim"],
                             usecols=self.usecols, dtype=np.float64, ndmin=2,
                             comments=None)
        except (ValueError, IndexError) as e:
            row = _bad_row(lines, self.lay["delim"], self.usecols)
            msg = " ".join(str(e).split())[:100]
            raise InputError(f"row {start + row} of the samples is not numbers ({msg})",
                             path=self.path, field=self.field) from None
        if arr.shape[0] != count:
            raise InputError(f"expected {count} rows of samples from row {start}, found "
                             f"{arr.shape[0]} (blank lines?)", path=self.path, field=self.field)
        # non-finite values (nan, inf written by a scope) pass: CaptureReader.read_raw
        # reports them, or leaves them to the pipeline (check_finite=False)
        if self.time_col is not None and self.check_time:
            t = arr[:, 0] * self.t_scale
            want = self.t0 + (start + np.arange(count)) * self.dt
            tol = 0.5 * self.dt + 1e-4 * np.maximum(np.abs(t), abs(self.t0))
            bad = np.abs(t - want) > tol
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise InputError(f"time column does not follow the sample interval "
                                 f"{self.dt:.6g} s at row {start + k} of the samples (expected "
                                 f"{want[k]:.9g} s)", path=self.path, field=self.time_name,
                                 value=float(t[k]))
        if self.time_col is not None:
            arr = arr[:, 1:]
        return self.restore(arr)


def _bad_row(lines, delim, usecols):
    for k, ln in enumerate(lines):
        f = ln.decode("utf-8", errors="replace").rstrip("\r").split(delim)
        if any(c >= len(f) or _num(f[c].strip().strip('"')) is None for c in usecols):
            return k
    return 0


def _scan(path, start):
    """Row count of the samples, the byte offset of every ``_INDEX_STEP``-th row, bytes/row."""
    size = Path(path).stat().st_size
    with open(path, "rb") as fp:
        # the end: the last non-blank byte
        end = size
        while end > start:
            fp.seek(max(start, end - 4096))
            blk = fp.read(end - max(start, end - 4096))
            stripped = blk.rstrip(b" \t\r\n")
            if stripped:
                end = max(start, end - 4096) + len(stripped)
                break
            end = max(start, end - 4096)
        index = [start]
        count = 0
        fp.seek(start)
        pos = start
        while pos < end:
            blk = fp.read(min(1 << 22, end - pos))
            if not blk:
                break
            nl = np.flatnonzero(np.frombuffer(blk, np.uint8) == 10)
            # rows whose start follows newline j: global row number count + j + 1
            first = (-(count + 1)) % _INDEX_STEP
            sel = nl[first::_INDEX_STEP]
            index.extend((pos + sel + 1).tolist())
            count += nl.size
            pos += len(blk)
    n = count + 1 if end > start else 0
    index = [i for i in index if i < end]
    return index, n, max((end - start) / max(n, 1), 1.0)


def open_reader(path, options):
    """Open a CSV/TSV capture (see the module docstring)."""
    from ..capture import CaptureInfo, CaptureReader, resolve_metadata

    p = Path(path)
    if not p.exists():
        raise InputError("no such file", path=p)
    if p.is_dir():
        raise InputError("is a folder, not a CSV file", path=p)
    with wrap_errors(p, "CSV/TSV capture"):
        lay = _probe(p, options)
        return _open(p, lay, options, CaptureInfo, CaptureReader, resolve_metadata)


def _open(p, lay, options, CaptureInfo, CaptureReader, resolve_metadata):
    kv = lay["kv"]
    names, units, cols = lay["names"], lay["units"], lay["data_cols"]
    lower = [n.lower() for n in names]
    stated_dtype = kv.get("ldv:dtype")
    # which column is time / sample index / signals
    time_idx = index_idx = None
    bases = [re.sub(r"\s*[\(\[].*$", "", n).strip() for n in lower]
    ulow = [u.strip().lower() for u in units]
    for k in range(len(cols)):
        if ulow[k] in TIME_UNITS or bases[k] in _TIME_NAMES or "time" in bases[k]:
            time_idx = k
            break
    if (ulow[0] in _INDEX_UNITS or bases[0] in _INDEX_NAMES) and time_idx != 0:
        index_idx = 0
    if time_idx is None and index_idx is None and lay["generic_names"] and len(cols) >= 2:
        time_idx = 0  # no names: the usual time, signal(s) layout
    sig = [k for k in range(len(cols)) if k not in (time_idx, index_idx)]
    if not sig:
        raise InputError("no signal column (only a time column)", path=p, field=names[0])
    iq = options.iq or (isinstance(stated_dtype, str) and stated_dtype.startswith("c"))
    choice = 0
    if options.channel is not None:
        want = str(options.channel).strip()
        hits = [j for j, k in enumerate(sig) if lower[k] == want.lower() or
                re.sub(r"\s*[\(\[].*$", "", lower[k]).strip() == want.lower()]
        if hits:
            choice = hits[0]
        elif want.isdigit() and 1 <= int(want) <= len(sig):
            choice = int(want) - 1
        else:
            raise InputError(f"no such signal column (columns: {', '.join(names[k] for k in sig)})",
                             path=p, field="--channel", value=want)
    elif len(sig) > (2 if iq else 1):
        raise InputError(f"{len(sig)} signal columns: give --channel (one of "
                         f"{', '.join(names[k] for k in sig)[:100]})", path=p, field="columns",
                         value=len(sig))
    take = sig[choice:choice + (2 if iq else 1)]
    if len(take) < (2 if iq else 1):
        raise InputError("I/Q needs two signal columns (I, then Q)", path=p, field="--iq",
                         value=names[sig[choice]])
    usecols = ([cols[time_idx]] if time_idx is not None else []) + [cols[k] for k in take]
    field = names[take[0]]
    # time base
    t_scale = _time_unit(units[time_idx], p, names[time_idx]) if time_idx is not None else 1.0
    h_unit = kv.get("horizontal units") or kv.get("horizontal unit")
    h_scale = TIME_UNITS.get(str(h_unit).strip().lower(), 1.0) if h_unit else 1.0
    fs = dt = None
    rate_field = None
    if _num(kv.get("ldv:sample_rate_hz", "")) is not None:
        fs = _num(kv["ldv:sample_rate_hz"])
        rate_field = "ldv:sample_rate_hz"
    else:
        for key in _RATE_KEYS:
            if key in kv and _num(kv[key]) is not None:
                fs, rate_field = _num(kv[key]), key
                break
        if fs is None:
            for key in _INTERVAL_KEYS:
                if key in kv and _num(kv[key]) is not None:
                    dt = _num(kv[key]) * h_scale
                    rate_field = key
                    break
    first = lay["first_rows"][0]
    t_first = _num(first[cols[time_idx]]) * t_scale if time_idx is not None else None
    rows = _Rows(lay, usecols=usecols, time_col=time_idx, t0=0.0, dt=1.0,
                 restore=lambda a: a, field=field)
    rows.t_scale = t_scale
    rows.time_name = names[time_idx] if time_idx is not None else None
    n = rows.n
    if n == 0:
        raise InputError("no samples", path=p, field=field)
    if fs is None and dt is None and time_idx is not None and n >= 2 \
            and options.sample_rate_hz is None:
        # the interval from the time column: a least-squares slope over the first rows
        # (their printed precision averages out); later rows are checked while reading
        m = min(n, 4096)
        lines = rows._lines(0, m)
        tt = np.array([_num(_fields(ln.decode("utf-8", errors="replace").replace(
            ",", "." if lay["decimal_comma"] else ","), lay["delim"])[
            cols[time_idx]]) for ln in lines], dtype=float)
        if not np.isfinite(tt).all():
            raise InputError("time column holds a non-number in the first rows", path=p,
                             field=names[time_idx])
        k = np.arange(m, dtype=float)
        d0 = float(np.median(np.diff(tt))) if m > 1 else 0.0
        if d0 > 0:  # fit only the rows before the first break in the time base
            off = np.abs(tt - tt[0] - k * d0) > 0.5 * d0 + 1e-4 * np.abs(tt)
            j = int(np.argmax(off)) if off.any() else m
            m = max(j, 2)
        dt = float(np.polyfit(k[:m], tt[:m], 1)[0]) * t_scale
        rate_field = names[time_idx]
        if not dt > 0:
            raise InputError("time column does not increase", path=p, field=names[time_idx],
                             value=float(tt[-1]))
    if fs is None and dt is not None:
        if not dt > 0:
            raise InputError("sample interval must be positive", path=p, field=rate_field,
                             value=dt)
        fs = 1.0 / dt
    # start time
    t0 = None
    start_field = "start_time_s"
    if _num(kv.get("ldv:start_time_s", "")) is not None:
        t0, start_field = _num(kv["ldv:start_time_s"]), "ldv:start_time_s"
    elif time_idx is not None:
        t0, start_field = t_first, names[time_idx]
    elif index_idx is not None and fs is not None:
        x0 = _num(first[cols[index_idx]]) or 0.0
        start = next((_num(kv[k]) for k in _START_KEYS if k in kv and _num(kv[k]) is not None),
                     None)
        if start is not None:
            t0, start_field = start * h_scale + x0 / fs, "Start"
    vunit = units[take[0]] if take[0] < len(units) else ""
    v_unit_kv = kv.get("vertical units") or kv.get("vertical unit") or ""
    vscale = _volt_scale(vunit or v_unit_kv)
    stated = {"sample_rate_hz": fs, "start_time_s": t0}
    for k in ("wavelength_m", "beam_angle_deg", "frequency_shift_hz", "volts_per_count"):
        if _num(kv.get(f"ldv:{k}", "")) is not None:
            stated[k] = _num(kv[f"ldv:{k}"])
    name, restore = _restorer(stated_dtype, iq, stated.get("volts_per_count"), vscale, p, field)
    if name.startswith(("float", "complex", "cf")) and vscale != 1.0 \
            and "volts_per_count" not in stated:
        stated["volts_per_count"] = vscale  # the file's unit (mV, ...) -> volts

    def field_of(k):
        return {"sample_rate_hz": rate_field or "sample interval",
                "start_time_s": start_field}.get(k, f"ldv:{k}")

    md = resolve_metadata(stated.get, options, path=p, field_of=field_of,
                          iq=name.startswith("c"))
    # the time column is checked against the file's own time base (unless the user overrides
    # the sample rate: then the file's time column is known to be wrong)
    rows.t0 = t_first if time_idx is not None else 0.0
    rows.dt = 1.0 / md["sample_rate_hz"]
    rows.check_time = time_idx is not None and options.sample_rate_hz is None
    rows.restore = restore
    info = CaptureInfo(path=str(p), group=None, format="csv", n_samples=int(n), dtype=name,
                       **md)
    return CaptureReader(info, rows, lambda: None)


def _restorer(stated, iq, vpc, vscale, path, field):
    """Stored type name and the conversion of parsed float64 columns to it."""
    if isinstance(stated, str) and stated:
        from ..capture import _PAIR_BASE, SAMPLE_TYPES

        if stated not in SAMPLE_TYPES:
            raise InputError("unknown sample type", path=path, field="ldv:dtype", value=stated)
        if stated.startswith("c") != bool(iq):
            raise InputError("sample type does not match the columns", path=path,
                             field="ldv:dtype", value=stated)
        base = _PAIR_BASE.get(stated, stated)
        scale = 1.0 if vpc is None else float(vpc)
        if np.dtype(base).kind in "iu":
            bdt = np.dtype(base)
            lim = np.iinfo(bdt)

            def to_counts(a):
                if not np.isfinite(a).all():
                    raise InputError(f"non-finite value where ldv:dtype states {bdt} counts",
                                     path=path, field=field)
                c = np.rint(a / scale)
                off = np.abs(c * scale - a) > 1e-6 * scale
                if off.any() or c.min() < lim.min or c.max() > lim.max:
                    raise InputError(f"values are not whole {bdt} counts of volts_per_count "
                                     f"{scale:g} (as ldv:dtype states)", path=path, field=field)
                c = c.astype(bdt)
                return c if stated in _PAIR_BASE else c[:, 0]
            return stated, to_counts
        if stated.startswith("complex"):
            cdt = np.dtype(stated)
            return stated, (lambda a: (a[:, 0] / scale + 1j * a[:, 1] / scale).astype(cdt))
        bdt = np.dtype(base)
        if stated in _PAIR_BASE:
            return stated, (lambda a: (a / scale).astype(bdt))
        return stated, (lambda a: (a[:, 0] / scale).astype(bdt))
    if iq:
        return "cf64", (lambda a: a)
    return "float64", (lambda a: a[:, 0])


# --- writing ---------------------------------------------------------------------------------
class Sink:
    """Streams a CSV capture: ``ldv:`` header lines, column names, one row per sample."""

    def __init__(self, path, stack):
        from ..atomic import atomic_path

        self.target = Path(path)
        tmp = stack.enter_context(atomic_path(self.target))
        self._fp = open(tmp, "w", encoding="utf-8", newline="\n")
        stack.callback(self._fp.close)
        self._delim = "\t" if self.target.suffix.lower() == ".tsv" else ","

    def start(self, dtype_name, meta):
        d = self._delim
        self._iq = dtype_name.startswith("c")
        self._scale = meta.get("volts_per_count") or 1.0
        self._fs = float(meta["sample_rate_hz"])
        self._t0 = float(meta["start_time_s"])
        self._n = 0
        self._fp.write(f"ldv-workbench capture{d}1\n")
        for k, v in meta.items():
            if v is None or isinstance(v, (list, dict)):
                continue
            self._fp.write(f"ldv:{k}{d}{_fmt(v)}\n")
        self._fp.write(f"Sample Interval{d}{1.0 / self._fs!r}\n")
        cols = ["Time (s)", "I (V)", "Q (V)"] if self._iq else ["Time (s)", "Voltage (V)"]
        self._fp.write(d.join(cols) + "\n")

    def write(self, block):
        step = 1 << 16  # rows formatted at a time: bounded memory for the text
        for a in range(0, block.shape[0], step):
            self._write(block[a:a + step])

    def _write(self, block):
        n = block.shape[0]
        t = (self._t0 + (self._n + np.arange(n)) / self._fs).tolist()
        if block.dtype.kind == "c":
            cols = [block.real, block.imag]
        elif block.ndim == 2:
            cols = [block[:, 0], block[:, 1]]
        else:
            cols = [block]
        cols = [(c.astype(np.float64) * self._scale).tolist() for c in cols]
        d = self._delim
        if len(cols) == 1:
            lines = [f"{a!r}{d}{b!r}" for a, b in zip(t, cols[0], strict=True)]
        else:
            lines = [f"{a!r}{d}{b!r}{d}{c!r}" for a, b, c in zip(t, cols[0], cols[1],
                                                                 strict=True)]
        self._fp.write("\n".join(lines))
        self._fp.write("\n")
        self._n += n

    def finish(self, n_samples):
        self._fp.close()


def _fmt(v):
    if isinstance(v, float):
        return repr(v)
    if hasattr(v, "item"):
        return _fmt(v.item())
    return str(v).replace("\n", " ")
