"""Batches on a Dask cluster: capture archives into tracks, fleets of drives into navigation
results and calibrations (``ldv batch process|navigate|calibrate``).

What runs where
---------------
- ``process``: every capture (or every capture of a drive file) becomes its track
  ``OUTDIR/NAME.h5`` (NAME = the input's stem), exactly as ``ldv process`` makes it.  The
  blocks of frames of a capture are analysed on the workers
  (:func:`ldvsig.pipeline.analyse_block_file`: each task opens the capture itself, so the
  samples are read where the task runs and only the per-frame spectral summaries travel);
  the sequential tracking runs once per capture, here, on the results in time order
  (:func:`ldvsig.pipeline.process_capture` with ``executor=``).  Several captures are
  driven at once from client threads.
- ``navigate`` / ``calibrate``: each drive or bench session is one task on a worker, which
  runs the single-machine command (``ldv navigate``, ``ldv calibrate bench|road``) with
  the same options, writing ``OUTDIR/NAME.nav.h5`` or ``OUTDIR/NAME.cal.json``.

Every result is written atomically by the command that makes it (temporary file, then
rename); a task of a worker lost mid-run is redone by the scheduler (Dask reschedules the
tasks of a lost worker), and its temporary file is removed at the end of the batch.  A bad
input fails its own item with the command's one-line message; the rest completes, and
``OUTDIR/summary.csv`` (and ``summary.md``) list every item with its status.  With
``resume`` an item whose output is already there, complete, and made from the same input
with the same options (``OUTDIR/.ldv-batch.json``) is skipped.

The cluster: a :class:`distributed.LocalCluster` with one single-threaded worker process
per core by default (so the same command works on a laptop), or a running scheduler
(``scheduler="tcp://host:8786"``).  FFTW plans, FFTW wisdom and numba's compiled kernels are
made once per worker process and reused by its later tasks; the FFT plans are timed once per
machine and read from its wisdom cache by every worker there
(:func:`ldvsig.wisdom.cached_plan`), so workers on one machine agree to the bit.

Reference: M. Rocklin, "Dask: Parallel Computation with Blocked algorithms and Task
Scheduling", Proc. 14th Python in Science Conf., 2015 (the scheduler's resilience to lost
workers: tasks whose results lived on a lost worker are recomputed).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import csv
import dataclasses
import functools
import io
import json
import math
import os
import shlex
import threading
import time
from pathlib import Path

from ldvsig.errors import InputError

__all__ = ["KINDS", "BatchItem", "ItemResult", "plan_items", "check_batch", "open_client",
           "run_batch",
           "write_summary", "summary_markdown"]

#: Output suffix of each kind of batch.
KINDS = {"process": ".h5", "navigate": ".nav.h5", "calibrate": ".cal.json"}
STATE_FILE = ".ldv-batch.json"


@dataclasses.dataclass(frozen=True)
class BatchItem:
    """One input of a batch and its output."""

    kind: str
    name: str
    input: str
    output: str


@dataclasses.dataclass(frozen=True)
class ItemResult:
    """What became of one item.

    Attributes
    ----------
    status : str
        ``"done"``, ``"skipped"`` (resumed: already done and valid) or ``"failed"``.
    message : str
        The one-line reason of a failure (the command's error), else "".
    wall_s : float
        Wall time of the item, s (0 when skipped).
    figures : dict
        Per-kind figures for the summary (frames and valid share; distance, errors and
        LDV calibration; calibrated scale error and mount angles with sigmas).
    """

    item: BatchItem
    status: str
    message: str = ""
    wall_s: float = 0.0
    figures: dict = dataclasses.field(default_factory=dict)


# ------------------------------------------------------------------------- planning
def _stem(path):
    name = Path(path).name
    for suf in (".sigmf-meta", ".sigmf-data", ".h5", ".hdf5", ".npy"):
        if name.lower().endswith(suf):
            return name[: -len(suf)]
    return Path(path).stem


def plan_items(kind, inputs, out_dir):
    """The items of a batch: output ``OUTDIR/NAME<suffix>`` for every input.

    Raises
    ------
    InputError
        Unknown kind, a missing input, two inputs of the same NAME, or an output that
        would be an input.
    """
    if kind not in KINDS:
        raise InputError(f"unknown batch kind (one of {', '.join(KINDS)})", field="kind",
                         value=kind)
    out_dir = Path(out_dir)
    items, seen = [], {}
    for p in inputs:
        if not Path(p).is_file():
            raise InputError("no such input file", path=p, field="input")
        name = _stem(p)
        if name in seen:
            raise InputError(f"two inputs named {name!r} ({seen[name]} and {p}): their "
                             "outputs would collide", path=p, field="input")
        seen[name] = p
        out = out_dir / (name + KINDS[kind])
        if out.resolve() == Path(p).resolve():
            raise InputError("output would overwrite the input", path=p, field="--output")
        items.append(BatchItem(kind, name, str(p), str(out)))
    return items


def _fingerprint(path, options):
    st = os.stat(path)
    return {"input": str(Path(path).resolve()), "size": st.st_size, "mtime_ns": st.st_mtime_ns,
            "options": list(options)}


def _output_ok(item):
    """The output exists and is complete (opens, holds its group or parses)."""
    out = Path(item.output)
    if not out.is_file():
        return False
    try:
        if item.kind == "calibrate":
            json.loads(out.read_text())
            return True
        import h5py

        with h5py.File(out, "r") as f:
            return ("track" if item.kind == "process" else "nav") in f
    except Exception:  # noqa: BLE001 - any unreadable output is redone
        return False


# ------------------------------------------------------------------------- the cluster
@contextlib.contextmanager
def open_client(scheduler=None, *, n_workers=None, dashboard=True):
    """A Dask client: of a running scheduler, or of a local cluster made (and closed) here.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``); None: a
        :class:`distributed.LocalCluster` on this machine.
    n_workers : int, optional
        Workers of the local cluster (default: one per core), one thread each.
    dashboard : bool
        Serve the local cluster's dashboard (``http://127.0.0.1:8787/status`` when the
        port is free; needs ``bokeh``).
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError("ldv batch needs dask.distributed: pip install "
                         "'ldv-workbench[batch]'", field="dask") from None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise InputError(f"cannot reach the Dask scheduler ({e})", field="--scheduler",
                             value=scheduler) from None
        try:
            yield client
        finally:
            client.close()
        return
    n = int(n_workers or os.cpu_count() or 1)
    if n < 1:
        raise InputError("need at least one worker", field="--workers", value=n_workers)
    try:
        import bokeh  # noqa: F401

        address = ":8787" if dashboard else None
    except ImportError:
        address = None
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=address, silence_logs=40)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


# ------------------------------------------------------------------------- running
@functools.lru_cache(maxsize=1)
def _parser():
    """The ``ldv`` parser, built once per process (it takes about 0.3 s)."""
    from .cli import build_parser

    return build_parser()


_PARSE_LOCK = threading.Lock()


def _parse_command(argv):
    """Parse one ``ldv`` command line; argparse errors become an InputError."""
    err = io.StringIO()
    try:
        with _PARSE_LOCK, contextlib.redirect_stderr(err):
            return _parser().parse_args(argv)
    except SystemExit:
        lines = [x for x in err.getvalue().strip().splitlines() if x.strip()]
        raise InputError(lines[-1] if lines else "bad options", field="--options",
                         value=" ".join(argv)) from None


def command_argv(item, options):
    """The single-machine command line that makes ``item``'s output."""
    if item.kind == "process":
        return ["process", item.input, "-o", item.output, *options]
    if item.kind == "navigate":
        return ["navigate", item.input, "-o", item.output, *options]
    what = "bench" if _is_bench(item.input) else "road"
    return ["calibrate", what, item.input, "-o", item.output, *options]


def _is_bench(path):
    try:
        import h5py

        with h5py.File(path, "r") as f:
            return "bench" in f
    except OSError:
        return False


def run_command(argv, **extra):
    """Run one ``ldv`` subcommand in this process: ``(status, message)``.

    ``extra`` attributes are set on the parsed namespace (``executor`` for ``process``).
    An :class:`InputError` gives status 2 and its one-line message; any other exception
    status 1 and ``"internal error: ..."``, so that one item cannot stop a batch.
    """
    try:
        args = _parse_command(list(argv))
        for k, v in extra.items():
            setattr(args, k, v)
        status = args.func(args)
    except InputError as e:
        return 2, str(e)
    except Exception as e:  # noqa: BLE001 - reported per item
        return 1, f"internal error: {type(e).__name__}: {e}"
    return int(status or 0), ""


def _figures(item):
    """Summary figures of a finished item, read back from its output."""
    try:
        if item.kind == "process":
            from ldvsig.track import load_track

            tr = load_track(item.output)
            n = len(tr.t)
            return {"frames": n, "valid_pct": 100.0 * float(tr.valid.mean()) if n else 0.0,
                    "duration_s": float(tr.t[-1] - tr.t[0]) if n else 0.0}
        if item.kind == "navigate":
            from .report import load_reference, summarize
            from .result import load_nav

            nav = load_nav(item.output)
            s = summarize(nav, load_reference(item.input))
            fig = {"mode": s.mode, "distance_m": s.distance_m, "reference": s.reference or "",
                   "max_error_m": s.max_error_m, "final_error_m": s.final_error_m}
            for k, (v, sig) in s.final_calibration.items():
                fig[k] = v
                fig[k + "_sigma"] = sig
            return fig
        cal = json.loads(Path(item.output).read_text())
        keep = ("method", "scale_error", "scale_error_sigma", "mount_yaw_deg",
                "mount_yaw_deg_sigma", "mount_pitch_deg", "mount_pitch_deg_sigma")
        return {k: cal[k] for k in keep if k in cal}
    except Exception as e:  # noqa: BLE001 - the figures are a courtesy
        return {"note": f"figures unavailable: {e}"}


def _remote_item(item, options):
    """Task body on a worker: run the item's command, then read its figures."""
    t0 = time.perf_counter()
    status, msg = run_command(command_argv(item, options))
    wall = time.perf_counter() - t0
    if status != 0:
        return ItemResult(item, "failed", msg or f"exit status {status}", wall)
    return ItemResult(item, "done", "", wall, _figures(item))


def _local_process_item(item, options, executor):
    """A capture driven from here: blocks analysed through ``executor``, tracked here."""
    t0 = time.perf_counter()
    status, msg = run_command(command_argv(item, options), executor=executor)
    wall = time.perf_counter() - t0
    if status != 0:
        return ItemResult(item, "failed", msg or f"exit status {status}", wall)
    return ItemResult(item, "done", "", wall, _figures(item))


def _load_state(out_dir):
    try:
        return json.loads((Path(out_dir) / STATE_FILE).read_text())
    except (OSError, ValueError):
        return {}


def _save_state(out_dir, state):
    from ldvsig.atomic import atomic_path

    with atomic_path(Path(out_dir) / STATE_FILE) as tmp:
        tmp.write_text(json.dumps(state, indent=1, sort_keys=True))


def _remove_orphan_temps(items):
    """Temporary files of our own outputs left by a worker killed mid-write."""
    for it in items:
        out = Path(it.output)
        for tmp in out.parent.glob(f".{out.name}.*"):
            with contextlib.suppress(OSError):
                tmp.unlink()


def check_batch(kind, inputs, out_dir, *, options=(), resume=False, force=False):
    """Plan a batch and check it before anything runs: ``(items, todo, skipped)``.

    Raises
    ------
    InputError
        Inputs that cannot be planned (:func:`plan_items`), options the command
        refuses, an output folder that is a file, or outputs already there without
        ``resume`` or ``force``.
    """
    options = [str(o) for o in options]
    items = plan_items(kind, inputs, out_dir)
    for it in items[:1]:  # the options are the same for every item: check them once
        _parse_command(command_argv(it, options))
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("output folder is a file", path=out_dir, field="--output")
    state = _load_state(out_dir)
    todo, skipped = [], []
    for it in items:
        if resume and state.get(it.name) == _fingerprint(it.input, options) and _output_ok(it):
            skipped.append(it)
            continue
        if Path(it.output).exists() and not (resume or force):
            raise InputError("output already exists (--resume to skip what is done, "
                             "--force to redo it)", path=it.output, field="--output")
        todo.append(it)
    return items, todo, skipped


def run_batch(kind, inputs, out_dir, *, options=(), client=None, resume=False, force=False,
              max_concurrent=None, progress=False):
    """Run a batch; returns the :class:`ItemResult` of every input, in input order.

    Parameters
    ----------
    kind : {"process", "navigate", "calibrate"}
        What to make of each input.
    inputs : sequence of str
        Capture files (or drive files with raw captures), drive files, or bench
        sessions / drives to calibrate.
    out_dir : str or os.PathLike
        Folder of the outputs and the summary (created if absent).
    options : sequence of str
        Options of the single-machine command, the same for every item (e.g.
        ``["--mode", "ins+ldv", "--smooth"]``); checked before anything runs.
    client : distributed.Client
        The cluster (see :func:`open_client`).
    resume : bool
        Skip items already done and valid with the same input and options.
    force : bool
        Replace outputs this batch makes that are already there (never other files).
    max_concurrent : int, optional
        Captures driven at once (``process``; default: twice the workers, at least 2).
    progress : bool
        A progress bar over the items on stderr.

    Raises
    ------
    InputError
        Bad options, inputs that cannot be planned, or outputs already there without
        ``resume`` or ``force``.
    """
    from ldvsig.progress import progress_bar

    options = [str(o) for o in options]
    items, todo, skipped = check_batch(kind, inputs, out_dir, options=options, resume=resume,
                                       force=force)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    state = _load_state(out_dir)
    results = {it.name: ItemResult(it, "skipped", "", 0.0, _figures(it)) for it in skipped}

    lock = threading.Lock()
    bar = progress_bar(total=len(items), desc=f"ldv batch {kind}", unit="item",
                       enabled=progress)
    bar.update(len(results))

    def record(res):
        with lock:
            results[res.item.name] = res
            if res.status == "done":
                state[res.item.name] = _fingerprint(res.item.input, options)
            else:
                state.pop(res.item.name, None)
            _save_state(out_dir, state)
            bar.update(1)

    try:
        if kind == "process":
            n_workers = max(1, len(client.scheduler_info().get("workers", {})))
            executor = client.get_executor(retries=1)
            n_drivers = int(max_concurrent or max(2, 2 * n_workers))
            with concurrent.futures.ThreadPoolExecutor(max_workers=n_drivers) as drivers:
                futs = [drivers.submit(_local_process_item, it, options, executor)
                        for it in todo]
                for f in concurrent.futures.as_completed(futs):
                    record(f.result())
        elif todo:
            from distributed import as_completed

            futs = client.map(_remote_item, todo, options=options, pure=False, retries=1)
            for f in as_completed(futs):
                try:
                    record(f.result())
                except Exception as e:  # noqa: BLE001 - e.g. KilledWorker after retries
                    it = todo[futs.index(f)]
                    record(ItemResult(it, "failed", f"task lost: {type(e).__name__}: {e}"))
    finally:
        bar.close()
        _remove_orphan_temps(todo)
    return [results[it.name] for it in items if it.name in results]


# ------------------------------------------------------------------------- summary
_COMMON = ("name", "input", "output", "status", "message", "wall_s")


def _columns(results):
    cols = []
    for r in results:
        for k in r.figures:
            if k not in cols:
                cols.append(k)
    return cols


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.6g}"
    return str(v)


def write_summary(results, out_dir):
    """``summary.csv`` and ``summary.md`` of a batch (atomically); returns their paths."""
    from ldvsig.atomic import atomic_path

    out_dir = Path(out_dir)
    cols = _columns(results)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(list(_COMMON) + cols)
    for r in results:
        w.writerow([r.item.name, r.item.input, r.item.output, r.status, r.message,
                    f"{r.wall_s:.3f}"] + [_cell(r.figures.get(c)) for c in cols])
    paths = (out_dir / "summary.csv", out_dir / "summary.md")
    with atomic_path(paths[0]) as tmp:
        tmp.write_text(buf.getvalue())
    with atomic_path(paths[1]) as tmp:
        tmp.write_text(summary_markdown(results))
    return paths


def _md_num(v, scale=1.0, fmt=".2f"):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    return format(float(v) * scale, fmt)


def _pm(v, sigma, scale):
    """``value ± sigma`` scaled, or a dash."""
    if v is None:
        return "–"
    return f"{_md_num(v, scale, '.1f')} ± {_md_num(sigma, scale, '.1f')}"


def summary_markdown(results):
    """A markdown table of a batch: one row per item, the figures of its kind."""
    if not results:
        return "# Batch summary\n\nNo items.\n"
    kind = results[0].item.kind
    n_ok = sum(r.status in ("done", "skipped") for r in results)
    lines = [f"# Batch summary: ldv {kind}", "",
             f"{n_ok} of {len(results)} items done"
             f" ({sum(r.status == 'skipped' for r in results)} skipped as already done)", ""]
    if kind == "process":
        lines += ["| capture | status | frames | valid % | wall (s) | message |",
                  "|---|---|---|---|---|---|"]
        for r in results:
            f = r.figures
            lines.append(f"| {r.item.name} | {r.status} | {f.get('frames', '–')} | "
                         f"{_md_num(f.get('valid_pct'), fmt='.1f')} | {r.wall_s:.1f} | "
                         f"{r.message} |")
    elif kind == "navigate":
        lines += ["| drive | status | mode | distance (km) | reference | max error (m) | "
                  "final error (m) | LDV scale error (ppm) | mount yaw (\u2033) | wall (s) | "
                  "message |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in results:
            f = r.figures
            k, ks = f.get("ldv_scale_error"), f.get("ldv_scale_error_sigma")
            y, ys = f.get("ldv_mount_yaw_rad"), f.get("ldv_mount_yaw_rad_sigma")
            scale = _pm(k, ks, 1e6)
            yaw = _pm(y, ys, 180.0 / math.pi * 3600.0)
            lines.append(f"| {r.item.name} | {r.status} | {f.get('mode', '–')} | "
                         f"{_md_num(f.get('distance_m'), 1e-3, '.2f')} | "
                         f"{f.get('reference') or '–'} | {_md_num(f.get('max_error_m'))} | "
                         f"{_md_num(f.get('final_error_m'))} | {scale} | {yaw} | "
                         f"{r.wall_s:.1f} | {r.message} |")
    else:
        lines += ["| session | status | method | scale error (ppm) | mount yaw (\u2033) | "
                  "mount pitch (\u2033) | wall (s) | message |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in results:
            f = r.figures

            def pm(key, scale, f=f):
                return _pm(f.get(key), f.get(key + "_sigma"), scale)

            lines.append(f"| {r.item.name} | {r.status} | {f.get('method', '–')} | "
                         f"{pm('scale_error', 1e6)} | {pm('mount_yaw_deg', 3600.0)} | "
                         f"{pm('mount_pitch_deg', 3600.0)} | {r.wall_s:.1f} | {r.message} |")
    failed = [r for r in results if r.status == "failed"]
    if failed:
        lines += ["", "## Failed", ""] + [f"- {r.message}" for r in failed]
    return "\n".join(lines) + "\n"


def split_options(text):
    """``--options`` text -> argument list (shell quoting rules)."""
    try:
        return shlex.split(text or "")
    except ValueError as e:
        raise InputError(f"cannot split the options ({e})", field="--options",
                         value=text) from None
