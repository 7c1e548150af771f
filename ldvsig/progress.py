"""Progress reporting: tqdm on stderr in the CLI, silent in library calls.

Library functions take ``progress=False`` and pass it to :func:`progress_bar`
as ``enabled``.  The ``ldv`` command asks for bars everywhere and lets one
policy decide (:func:`cli_policy`): a bar is drawn only on a terminal (or with
``--progress``), never with ``--quiet`` or ``TQDM_DISABLE`` set in the
environment, so logs and pipes get no carriage-return noise.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import sys

__all__ = ["progress_bar", "progress_enabled", "status_enabled", "cli_policy", "cli_progress"]

# None: library call (the caller's ``enabled`` decides); True/False: the CLI's decision
_POLICY = contextvars.ContextVar("ldv_progress_policy", default=None)


def _env_disabled():
    v = os.environ.get("TQDM_DISABLE", "")
    return v.strip().lower() not in ("", "0", "false", "no", "off")


def progress_enabled(requested):
    """Whether a bar asked for with ``requested`` is drawn under the current policy."""
    if not requested or _env_disabled():
        return False
    policy = _POLICY.get()
    return bool(requested) if policy is None else policy


def cli_progress():
    """What a command passes as ``progress``: the CLI's policy inside ``ldv``, else
    whether stderr is a terminal (a command function called from elsewhere)."""
    policy = _POLICY.get()
    if policy is not None:
        return policy
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def status_enabled():
    """Whether stage messages (one line each, fine in logs) are wanted: not with --quiet."""
    return not _QUIET.get()


_QUIET = contextvars.ContextVar("ldv_quiet", default=False)


@contextlib.contextmanager
def cli_policy(*, force=None, quiet=False, stream=None):
    """The CLI's progress policy for the duration of a command.

    Parameters
    ----------
    force : bool, optional
        ``True`` (``--progress``): bars even off a terminal; ``False``: none;
        None: only when ``stream`` is a terminal.
    quiet : bool
        ``--quiet``: no bars.
    stream : file, optional
        Where bars go (default ``sys.stderr``).
    """
    stream = sys.stderr if stream is None else stream
    if quiet:
        show = False
    elif force is not None:
        show = bool(force)
    else:
        try:
            show = stream.isatty()
        except (AttributeError, ValueError):
            show = False
    tok = _POLICY.set(show)
    tq = _QUIET.set(bool(quiet))
    try:
        yield show
    finally:
        _POLICY.reset(tok)
        _QUIET.reset(tq)


def progress_bar(iterable=None, *, total=None, desc=None, unit="it", enabled=False, **kwargs):
    """Wrap ``iterable`` in a tqdm bar on stderr if :func:`progress_enabled`, else a silent one.

    The plain terminal tqdm is used (``tqdm.auto`` imports asyncio: 0.1 s of
    start-up for a notebook bar no CLI draws).
    """
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc=desc, unit=unit,
                disable=not progress_enabled(enabled),
                file=sys.stderr, leave=False, dynamic_ncols=True, **kwargs)
