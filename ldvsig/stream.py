"""Live sample streams: the wire format, the sources ``ldv live`` reads, and the pacer.

Wire format
-----------
A stream is raw little-endian samples, optionally preceded by a one-line header::

    LDVSTREAM1 {"kind": "ldv", "dtype": "int16", "sample_rate_hz": 20e6,
                "wavelength_m": 1.55e-6, "beam_angle_deg": 80, "start_time_s": 0,
                "frequency_shift_hz": 0, "first_sample": 0, "wall_time_s": ...}\\n

(one line: the magic ``LDVSTREAM1``, a space, a JSON object, a newline).  The
header states what the flags of ``ldv live`` would otherwise have to (``dtype``,
``sample_rate_hz`` and the LDV attributes of a capture, ``formats.md``) and
``first_sample``, the index of the connection's first sample in the stream's
time base: after a reconnect the reader knows how many samples were lost, so
the frames that fell into the gap are reported as such and later frames keep
their times.  Without a header the samples are taken as contiguous (a note on
stderr says so after a reconnect).  ``wall_time_s`` (optional) is the wall-clock
time (``time.time()``) at which sample 0 was due: the latency benchmark measures
from it.  An IMU stream (``"kind": "imu"``) carries records of 7 little-endian
float64 ``t, dtheta_xyz (rad), dvel_xyz (m/s)`` (``formats.md`` increments) and
``rate_hz``, ``first_record``.

Sources (:func:`open_source`)
-----------------------------
``-`` (stdin), a named pipe or a file (read as it grows with ``follow``),
``tcp://HOST:PORT`` (connect; reconnect when the peer goes away) and a growing
HDF5 capture written by another process in SWMR mode (``CAP.h5``; its end is
the ``/capture/stream_end`` dataset of :class:`SwmrCaptureWriter` when present).
A reader thread (:class:`StreamReader`) turns any of them into events on a
queue, so a slow consumer never makes the source block and a stalled source
never blocks the consumer.
"""

from __future__ import annotations

import json
import os
import queue
import select
import socket
import stat
import sys
import threading
import time
from pathlib import Path

import numpy as np

from .errors import InputError

__all__ = ["MAGIC", "encode_header", "parse_header", "StreamReader", "open_source",
           "SwmrCaptureWriter", "Pacer", "serve_stream", "IMU_RECORD"]

MAGIC = b"LDVSTREAM1 "
IMU_RECORD = np.dtype([("t", "<f8"), ("dtheta", "<f8", 3), ("dvel", "<f8", 3)])
_DTYPES = {"int16": np.dtype("<i2"), "float32": np.dtype("<f4")}
_MAX_HEADER = 65536


def encode_header(meta):
    """The header line for ``meta`` (a dict of JSON values), bytes."""
    return MAGIC + json.dumps(meta, separators=(",", ":")).encode() + b"\n"


def parse_header(line, *, source="stream"):
    """Parse a header line (``MAGIC`` + JSON + newline) into a dict.

    Raises
    ------
    InputError
        Not JSON, not an object, or a bad ``dtype``.
    """
    body = line[len(MAGIC):].strip()
    try:
        meta = json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(f"stream header is not JSON ({e.msg if hasattr(e, 'msg') else e})",
                         path=source, field="header", value=body[:60]) from None
    if not isinstance(meta, dict):
        raise InputError("stream header must be a JSON object", path=source, field="header",
                         value=body[:60])
    kind = meta.get("kind", "ldv")
    if kind == "ldv" and meta.get("dtype", "int16") not in _DTYPES:
        raise InputError("stream dtype must be int16 or float32", path=source,
                         field="header.dtype", value=meta.get("dtype"))
    return meta


# ---------------------------------------------------------------------------------------------
class _FdConn:
    """A readable file descriptor (stdin, FIFO, file, socket) with select() timeouts."""

    def __init__(self, fd, closer=None, sock=None):
        self.fd = fd
        self._closer = closer
        self.sock = sock

    def read(self, n, timeout):
        """Up to n bytes; b"" at end of stream; None if nothing came within timeout."""
        r, _, _ = select.select([self.fd], [], [], timeout)
        if not r:
            return None
        try:
            if self.sock is not None:
                return self.sock.recv(n)
            return os.read(self.fd, n)
        except (ConnectionResetError, BrokenPipeError, OSError):
            return b""

    def close(self):
        if self._closer is not None:
            try:
                self._closer()
            except OSError:
                pass
            self._closer = None


class _Source:
    """Opens connections to one source; ``reconnect`` says whether it can do so again."""

    def __init__(self, url, *, follow=False, reconnect=None):
        self.url = url
        self.follow = follow
        self.kind = None
        self.reconnect = False
        self.path = None
        if url == "-":
            self.kind = "stdin"
        elif url.startswith("tcp://"):
            self.kind = "tcp"
            self.reconnect = True
            host, _, port = url[6:].rpartition(":")
            try:
                self.addr = (host or "127.0.0.1", int(port))
            except ValueError:
                raise InputError("expected tcp://HOST:PORT", field="--input",
                                 value=url) from None
        else:
            p = Path(url)
            if not p.exists():
                raise InputError("no such file or pipe", path=url, field="--input")
            self.path = p
            mode = p.stat().st_mode
            if stat.S_ISFIFO(mode):
                self.kind = "fifo"
            elif stat.S_ISREG(mode):
                self.kind = "file"
            else:
                raise InputError("not a file, named pipe, '-' or tcp://HOST:PORT",
                                 path=url, field="--input")
        if reconnect is not None and self.kind in ("tcp", "fifo"):
            self.reconnect = bool(reconnect)

    def open(self, stop, note):
        """A new connection (retrying TCP until ``stop`` is set); None if stopped."""
        if self.kind == "stdin":
            return _FdConn(sys.stdin.buffer.fileno())
        if self.kind == "tcp":
            waited = False
            while not stop.is_set():
                s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                try:
                    s.settimeout(1.0)
                    s.connect(self.addr)
                    s.settimeout(None)
                    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
                    if waited:
                        note(f"connected to {self.url}")
                    return _FdConn(s.fileno(), s.close, sock=s)
                except OSError:
                    s.close()
                    if not waited:
                        note(f"waiting for {self.url} (connection refused; retrying)")
                        waited = True
                    stop.wait(0.2)
            return None
        # fifo / file (opening a FIFO blocks until a writer opens it: this is the
        # reader thread, a daemon)
        fd = os.open(self.path, os.O_RDONLY)
        return _FdConn(fd, lambda: os.close(fd))


class StreamReader(threading.Thread):
    """Reader thread: a source -> ``("meta", dict)``, ``("data", first_sample, samples,
    wall_s)``, ``("note", text)`` and ``("end", reason)`` events on :attr:`events`.

    Parameters
    ----------
    url : str
        ``-``, a FIFO or file path, ``tcp://HOST:PORT`` or an HDF5 capture (``.h5``,
        SWMR).
    meta : dict
        Stream attributes from the flags (``dtype``, ``sample_rate_hz``, ...); a header
        overrides them (a note says where they differ).
    kind : {"ldv", "imu"}
        What the stream carries.
    stall_s : float
        A note is posted when no byte came for this long, s.
    follow : bool
        Keep reading a regular file as it grows (end only on ``stop()``).
    idle_exit_s : float or None
        End the stream after this long without data, s (None: never).
    reconnect : bool or None
        After the source closes, connect again (TCP) or wait for the next writer (named
        pipe); None: yes for TCP, no for a pipe.
    chunk_bytes : int
        Largest read, bytes.
    """

    def __init__(self, url, meta=None, *, kind="ldv", stall_s=1.0, follow=False,
                 idle_exit_s=None, reconnect=None, chunk_bytes=1 << 20):
        super().__init__(daemon=True, name=f"ldv-reader-{kind}")
        self.url = str(url)
        self.flags = dict(meta or {})
        self.kind = kind
        self.stall_s = float(stall_s)
        self.idle_exit_s = idle_exit_s
        self.chunk_bytes = int(chunk_bytes)
        self.events = queue.Queue()
        self._stop = threading.Event()
        self.n_bytes = 0
        self.h5 = self.url.endswith((".h5", ".hdf5")) and kind == "ldv"
        self.src = None if self.h5 else _Source(self.url, follow=follow, reconnect=reconnect)
        if self.h5 and not Path(self.url).exists():
            raise InputError("no such file", path=self.url, field="--input")

    def stop(self):
        self._stop.set()

    def _note(self, text):
        self.events.put(("note", text))

    # -- raw byte streams ---------------------------------------------------------------------
    def _itemsize(self, meta):
        return IMU_RECORD.itemsize if self.kind == "imu" else _DTYPES[meta["dtype"]].itemsize

    def _decode(self, buf, meta):
        if self.kind == "imu":
            rec = np.frombuffer(buf, dtype=IMU_RECORD)
            return rec.copy()
        return np.frombuffer(buf, dtype=_DTYPES[meta["dtype"]]).astype(
            _DTYPES[meta["dtype"]].newbyteorder("="), copy=True)

    def run(self):
        try:
            if self.h5:
                self._run_h5()
            else:
                self._run_bytes()
        except InputError as e:
            self.events.put(("error", str(e)))
        except Exception as e:  # noqa: BLE001 - the consumer reports it and closes cleanly
            self.events.put(("error", f"{self.url}: reader failed: {type(e).__name__}: {e}"))

    def _run_bytes(self):
        src = self.src
        index = 0              # next sample (record) index of the stream
        first_conn = True
        meta = None
        while not self._stop.is_set():
            conn = src.open(self._stop, self._note)
            if conn is None:
                break
            if not first_conn:
                self._note(f"{self.url}: reconnected")
            got = self._connection(conn, meta, index, first_conn)
            conn.close()
            if got is None:
                break
            meta, index, ended = got
            first_conn = False
            if ended == "stop" or not src.reconnect:
                break
            if ended == "bad-header" and src.kind == "fifo":
                pass
            self._note(f"{self.url}: source closed after sample {index}; waiting to "
                       "reconnect")
        self.events.put(("end", "stopped" if self._stop.is_set() else "end of stream"))

    def _read_header(self, conn, meta_prev):
        """Peek for a header; return (meta or None, leftover bytes) or None at EOF/stop."""
        buf = b""
        while len(buf) < len(MAGIC):
            b = conn.read(len(MAGIC) - len(buf), 0.2)
            if self._stop.is_set():
                return None
            if b is None:
                continue
            if b == b"":
                return (None, buf) if buf else None
            buf += b
            if not MAGIC.startswith(buf[:len(MAGIC)]):
                return (None, buf)
        while b"\n" not in buf:
            if len(buf) > _MAX_HEADER:
                raise InputError("stream header longer than 64 KiB (garbage?)",
                                 path=self.url, field="header")
            b = conn.read(4096, 0.5)
            if self._stop.is_set():
                return None
            if b is None:
                continue
            if b == b"":
                raise InputError("stream ended inside its header", path=self.url,
                                 field="header")
            buf += b
        line, _, rest = buf.partition(b"\n")
        return parse_header(line, source=self.url), rest

    def _connection(self, conn, meta, index, first):
        try:
            got = self._read_header(conn, meta)
        except InputError as e:
            self._note(f"{e}; dropping the connection")
            return meta, index, "bad-header"
        if got is None:
            return None if self._stop.is_set() else (meta, index, "eof")
        head, rest = got
        new = dict(self.flags)
        if head is not None:
            for k, v in head.items():
                if k in self.flags and self.flags[k] is not None and self.flags[k] != v \
                        and k not in ("first_sample", "first_record", "wall_time_s"):
                    self._note(f"{self.url}: header {k}={v!r} overrides the flag's "
                               f"{self.flags[k]!r}")
                new[k] = v
            key = "first_record" if self.kind == "imu" else "first_sample"
            if key in head:
                start = int(head[key])
                if not first and start != index:
                    self._note(f"{self.url}: stream resumes at sample {start} "
                               f"({start - index:+d} from the expected {index})")
                index = start
        elif not first:
            self._note(f"{self.url}: no header after reconnect: samples taken as "
                       f"contiguous from {index} (times may be off if some were lost)")
        if meta is None or head is not None:
            if self.kind == "ldv":
                missing = [k for k in ("dtype", "sample_rate_hz", "wavelength_m",
                                       "beam_angle_deg") if new.get(k) is None]
                if missing:
                    raise InputError("stream has no header: give " + ", ".join(
                        "--" + k.replace("_hz", "").replace("_m", "").replace("_deg", "")
                        .replace("_", "-") for k in missing), path=self.url,
                        field="--input")
            meta = new
            self.events.put(("meta", dict(meta)))
        item = self._itemsize(meta)
        pending = bytearray(rest)
        last_data = time.monotonic()
        stalled = False
        while not self._stop.is_set():
            b = conn.read(self.chunk_bytes, 0.1)
            now = time.monotonic()
            if b is None:
                idle = now - last_data
                if not stalled and idle >= self.stall_s:
                    stalled = True
                    self._note(f"{self.url}: no data for {idle:.1f} s (source stalled)")
                if self.idle_exit_s is not None and idle >= self.idle_exit_s:
                    self._stop.set()
                    return meta, index, "stop"
                continue
            if b == b"":
                if self.src.kind == "file" and self.src.follow:
                    self._stop.wait(0.01)
                    continue
                if len(pending):
                    self._note(f"{self.url}: {len(pending)} byte(s) of a partial sample "
                               "at the end of the connection dropped")
                return meta, index, "eof"
            if stalled:
                self._note(f"{self.url}: data again after {now - last_data:.1f} s")
                stalled = False
            last_data = now
            self.n_bytes += len(b)
            pending += b
            n = len(pending) // item
            if n:
                cut = n * item
                arr = self._decode(bytes(pending[:cut]), meta)
                del pending[:cut]
                self.events.put(("data", index, arr, time.time()))
                index += n
        return meta, index, "stop"

    # -- HDF5 SWMR --------------------------------------------------------------------------
    def _run_h5(self):
        import h5py

        from .capture import _check_attrs, _check_shift

        group = self.flags.get("group") or "/capture"
        deadline = time.monotonic() + 10.0
        while True:
            try:
                f = h5py.File(self.url, "r", libver="latest", swmr=True)
                break
            except OSError as e:
                if time.monotonic() > deadline or self._stop.is_set():
                    raise InputError(f"cannot open the capture for SWMR reading ({e})",
                                     path=self.url) from None
                self._stop.wait(0.1)
        with f:
            if group not in f or "adc" not in f[group]:
                raise InputError("missing dataset", path=self.url,
                                 field=f"{group.rstrip('/')}/adc")
            g = f[group]
            ds = g["adc"]
            fs, t0, wl, th, vpc = _check_attrs(lambda k: g.attrs.get(k), path=self.url,
                                               prefix=f"{group}@")
            shift = _check_shift(g.attrs.get("frequency_shift_hz"), fs, path=self.url,
                                 field=f"{group}@frequency_shift_hz")
            dt = "int16" if ds.dtype == np.int16 else "float32"
            meta = dict(self.flags, dtype=dt, sample_rate_hz=fs, start_time_s=t0,
                        wavelength_m=wl, beam_angle_deg=th, frequency_shift_hz=shift,
                        first_sample=0)
            if "stream_wall_time_s" in g.attrs:
                meta["wall_time_s"] = float(g.attrs["stream_wall_time_s"])
            self.events.put(("meta", meta))
            end_ds = g.get("stream_end")
            pos = 0
            last_data = time.monotonic()
            stalled = False
            step = max(1, self.chunk_bytes // ds.dtype.itemsize)
            while not self._stop.is_set():
                ds.refresh()
                n = ds.shape[0]
                if n > pos:
                    if stalled:
                        self._note(f"{self.url}: data again after "
                                   f"{time.monotonic() - last_data:.1f} s")
                        stalled = False
                    while pos < n and not self._stop.is_set():
                        m = min(n - pos, step)
                        arr = np.asarray(ds[pos:pos + m])
                        self.events.put(("data", pos, arr, time.time()))
                        pos += m
                    last_data = time.monotonic()
                    continue
                if end_ds is not None:
                    end_ds.refresh()
                    if int(end_ds[0]) >= 0 and pos >= int(end_ds[0]):
                        break
                idle = time.monotonic() - last_data
                if not stalled and idle >= self.stall_s:
                    stalled = True
                    self._note(f"{self.url}: capture stopped growing {idle:.1f} s ago")
                if self.idle_exit_s is not None and idle >= self.idle_exit_s:
                    break
                self._stop.wait(0.005)
        self.events.put(("end", "stopped" if self._stop.is_set() else "end of capture"))


def open_source(url, meta=None, **kw):
    """A started :class:`StreamReader` for ``url`` (see there)."""
    r = StreamReader(url, meta, **kw)
    r.start()
    return r


# ---------------------------------------------------------------------------------------------
class SwmrCaptureWriter:
    """A capture file that grows while other processes read it (HDF5 SWMR).

    The spec's ``/capture/adc`` with its attributes, plus ``/capture/stream_end``
    (shape (1,), int64: -1 while growing, the final sample count once closed) and
    the attribute ``stream_wall_time_s`` (wall-clock time sample 0 was due).
    Unlike every other writer of the workbench the file is at its final name from
    the start: that is the point of it.  An existing file is refused.

    Parameters
    ----------
    path : str or os.PathLike
    meta : dict
        ``dtype``, ``sample_rate_hz``, ``start_time_s``, ``wavelength_m``,
        ``beam_angle_deg``, ``frequency_shift_hz``, ``wall_time_s``.
    """

    def __init__(self, path, meta, *, chunk=1 << 18):
        import h5py

        self.path = Path(path)
        if self.path.exists():
            raise InputError("output exists (refusing to replace it)", path=path,
                             field="--output")
        self.f = h5py.File(self.path, "w", libver="latest")
        g = self.f.create_group("capture")
        dt = _DTYPES[meta["dtype"]].newbyteorder("=")
        self.ds = g.create_dataset("adc", shape=(0,), maxshape=(None,), dtype=dt,
                                   chunks=(chunk,))
        self.end = g.create_dataset("stream_end", data=np.array([-1], np.int64))
        for k in ("sample_rate_hz", "start_time_s", "wavelength_m", "beam_angle_deg",
                  "frequency_shift_hz"):
            g.attrs[k] = float(meta.get(k, 0.0) or 0.0)
        g.attrs["stream_wall_time_s"] = float(meta.get("wall_time_s", time.time()))
        self.f.swmr_mode = True
        self.n = 0

    def write(self, samples):
        """Append samples and flush them (readers see them after their ``refresh``)."""
        m = len(samples)
        self.ds.resize((self.n + m,))
        self.ds[self.n:] = samples
        self.n += m
        self.ds.flush()

    def close(self):
        if self.f is not None:
            self.end[0] = self.n
            self.end.flush()
            self.f.close()
            self.f = None


class Pacer:
    """Release samples no earlier than their real-time instant (times a speed factor).

    ``wait(n_done)`` sleeps until sample ``n_done`` is due: ``t_wall0 + n_done / (fs
    speed)``; ``speed <= 0`` never sleeps.
    """

    def __init__(self, fs, speed, *, t_wall0=None):
        self.rate = float(fs) * float(speed) if speed and speed > 0 else 0.0
        self.t_wall0 = time.time() if t_wall0 is None else float(t_wall0)
        self._t_mono0 = time.monotonic() - (time.time() - self.t_wall0)

    def wait(self, n_done):
        if self.rate <= 0:
            return
        due = self._t_mono0 + n_done / self.rate
        d = due - time.monotonic()
        if d > 0:
            time.sleep(d)


def serve_stream(dest, meta, blocks, *, speed=1.0, chunk=None, header=True, note=print,
                 wall_time_s=None, stdout=None):
    """Send ``blocks`` (iterable of sample arrays) to ``dest`` paced at real time.

    Parameters
    ----------
    dest : str
        ``-`` (stdout), ``tcp://HOST:PORT`` (listen; serve one client at a time, the
        next connection gets a fresh header with its ``first_sample``), a named pipe or
        file path, or ``*.h5`` (a growing SWMR capture, :class:`SwmrCaptureWriter`).
    meta : dict
        Header fields (``dtype``, ``sample_rate_hz``, ... ; ``wall_time_s`` is set here).
    blocks : iterable of ndarray
        Samples, in order.
    speed : float
        Real-time factor (1: real time; 0: as fast as possible).
    chunk : int, optional
        Samples per write (default 1 ms of samples): the pacing granularity.
    header : bool
        Send the header line.
    note : callable
        Where status lines go.
    wall_time_s : float, optional
        Wall-clock time (``time.time()``) at which sample 0 is due (default: now); two
        streams given the same one (e.g. the LDV and the IMU) are paced in step.
    stdout : text stream, optional
        The stream whose ``.buffer`` ``-`` means (default ``sys.stdout``; the CLI passes the
        real one, which ``--quiet`` does not silence).

    Returns
    -------
    int
        Samples sent (samples due while no TCP client was connected are not sent).
    """
    imu = meta.get("kind") == "imu"
    fs = float(meta["rate_hz"] if imu else meta["sample_rate_hz"])
    dtype = IMU_RECORD if imu else _DTYPES[meta["dtype"]]
    first_key = "first_record" if imu else "first_sample"
    chunk = int(chunk or (1 if imu else max(1, round(fs * 1e-3))))
    pacer = Pacer(fs, speed, t_wall0=wall_time_s)
    meta = dict(meta, wall_time_s=pacer.t_wall0 if pacer.rate else None)
    is_h5 = dest.endswith((".h5", ".hdf5")) and not imu
    sent = 0
    n_done = 0
    srv = conn = out = None
    h5w = None

    def head(first):
        return encode_header(dict(meta, **{first_key: first})) if header else b""

    try:
        if is_h5:
            h5w = SwmrCaptureWriter(dest, meta)
        elif dest.startswith("tcp://"):
            host, _, port = dest[6:].rpartition(":")
            srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            srv.bind((host or "127.0.0.1", int(port)))
            srv.listen(1)
            srv.setblocking(False)
            note(f"serving on {dest}")
        elif dest == "-":
            out = (stdout or sys.stdout).buffer
        else:
            p = Path(dest)
            if p.exists() and not stat.S_ISFIFO(p.stat().st_mode):
                raise InputError("output exists and is not a named pipe (refusing to replace "
                                 "it)", path=dest, field="--output")
            out = open(dest, "wb")  # noqa: SIM115 - closed in finally
        if out is not None:
            out.write(head(0))
        for block in blocks:
            block = np.ascontiguousarray(block, dtype=dtype)
            for a in range(0, len(block), chunk):
                part = block[a:a + chunk]
                n_done += len(part)
                pacer.wait(n_done)
                if h5w is not None:
                    h5w.write(part)
                    sent += len(part)
                    continue
                if srv is not None:
                    if conn is None:
                        try:
                            conn, _ = srv.accept()
                            conn.setblocking(True)
                            conn.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
                            conn.sendall(head(n_done - len(part)))
                            note(f"client connected at sample {n_done - len(part)}")
                        except BlockingIOError:
                            continue
                    try:
                        conn.sendall(part.view(np.uint8))
                        sent += len(part)
                    except OSError:
                        note(f"client went away at sample {n_done}")
                        conn.close()
                        conn = None
                    continue
                out.write(part.view(np.uint8))
                out.flush()
                sent += len(part)
    except BrokenPipeError:
        note(f"reader closed the stream after {sent} samples")
    finally:
        if h5w is not None:
            h5w.close()
        if conn is not None:
            conn.close()
        if srv is not None:
            srv.close()
        if out is not None and dest != "-":
            out.close()
        elif out is not None:
            try:
                out.flush()
            except BrokenPipeError:
                pass
    return sent


# ---------------------------------------------------------------------------------------------
def simulated_stream(*, duration_s, sample_rate_hz, speed_mps, loop_s=None, **options):
    """Stream attributes and sample blocks of a simulated capture (the test source).

    Parameters
    ----------
    duration_s : float or None
        Length of the stream, s (None: endless, only with ``loop_s``).
    sample_rate_hz, speed_mps, **options
        As for :func:`ldvsig.simulate.simulate_capture` (Hz, m/s).
    loop_s : float, optional
        Simulate this many seconds once and repeat them (the simulator alone needs
        most of two cores at 20 MS/s; a loop costs nothing).  The speed profile then
        restarts every loop.

    Returns
    -------
    meta : dict
        Header fields.
    blocks : iterator of ndarray
        The samples, in blocks of about 2**20.
    """
    from .simulate import _generate, _plan, simulate_capture

    fs = float(sample_rate_hz)
    if loop_s is None:
        if duration_s is None:
            raise InputError("an endless stream needs --loop", field="--duration")
        plan = _plan(duration_s, fs, speed_mps, options)
        blocks = (q for _s0, q, _c, _tr in _generate(plan))
    else:
        plan = _plan(loop_s, fs, speed_mps, options)
        x, _truth = simulate_capture(duration_s=loop_s, sample_rate_hz=fs, speed_mps=speed_mps,
                                     **options)
        total = None if duration_s is None else int(round(duration_s * fs))

        def gen():
            sent = 0
            step = 1 << 20
            while total is None or sent < total:
                for a in range(0, len(x), step):
                    part = x[a:a + step]
                    if total is not None:
                        part = part[:total - sent]
                    if not len(part):
                        return
                    yield part
                    sent += len(part)

        blocks = gen()
    meta = {"kind": "ldv", "dtype": "int16" if plan.quantize else "float32",
            "sample_rate_hz": fs, "wavelength_m": plan.wl, "beam_angle_deg": plan.theta,
            "start_time_s": plan.t0, "frequency_shift_hz": plan.f_shift}
    return meta, blocks


def replay_stream(path, *, group=None, chunk=1 << 20):
    """Stream attributes and sample blocks of an existing capture file (any format), or of
    every capture of a drive file (``/ldv/captures/*``, one after the other; they must
    follow each other without a gap)."""
    from .capture import capture_format, list_captures, open_capture

    if group is None and capture_format(path) == "hdf5":
        infos = sorted(list_captures(path), key=lambda i: i.start_time_s)
    else:
        with open_capture(path, group=group or "/capture") as rd:
            infos = [rd.info]
    inf = infos[0]
    for a, b in zip(infos[:-1], infos[1:], strict=True):
        if abs(b.start_time_s - a.end_time_s) > 0.5 / a.sample_rate_hz:
            raise InputError("captures of a replayed drive must follow each other",
                             path=b.path, field="start_time_s", value=b.start_time_s)
    meta = {"kind": "ldv", "dtype": inf.dtype, "sample_rate_hz": inf.sample_rate_hz,
            "wavelength_m": inf.wavelength_m, "beam_angle_deg": inf.beam_angle_deg,
            "start_time_s": inf.start_time_s, "frequency_shift_hz": inf.frequency_shift_hz}

    def gen():
        for i in infos:
            with open_capture(i.path, group=i.group or "/capture") as rd:
                for a in range(0, i.n_samples, chunk):
                    yield rd.read_raw(a, min(chunk, i.n_samples - a), check_finite=False)

    return meta, gen()
