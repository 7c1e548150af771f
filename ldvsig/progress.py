"""Progress reporting: tqdm on stderr in the CLI, silent in library calls."""

from __future__ import annotations

import sys

__all__ = ["progress_bar"]


def progress_bar(iterable=None, *, total=None, desc=None, unit="it", enabled=False, **kwargs):
    """Wrap ``iterable`` in a tqdm bar on stderr if ``enabled``, else a silent one.

    Library functions take ``progress=False`` and pass it here as ``enabled``;
    the CLI passes ``True``.  The plain terminal tqdm is used (``tqdm.auto``
    imports asyncio: 0.1 s of start-up for a notebook bar no CLI draws).
    """
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc=desc, unit=unit, disable=not enabled,
                file=sys.stderr, leave=False, dynamic_ncols=True, **kwargs)
