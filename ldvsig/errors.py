"""Errors for bad input.

Every problem with a user's file or argument is raised as :class:`InputError`,
whose message is one line naming the file, the field and the offending value.
The CLI turns it into ``ldv: error: ...`` on stderr and exit status 2.
"""

from __future__ import annotations

__all__ = ["InputError", "require"]


class InputError(ValueError):
    """Bad input: one clear line naming the file, the field and the value.

    Parameters
    ----------
    message : str
        What is wrong and, where it helps, what was expected.
    path : str or os.PathLike, optional
        The file concerned.
    field : str, optional
        The dataset, attribute or option concerned (e.g. ``/capture/adc``).
    value : object, optional
        The offending value (shown with ``repr``, shortened).
    """

    def __init__(self, message, *, path=None, field=None, value=None,
                 show_value=None):
        self.path = None if path is None else str(path)
        self.field = field
        self.value = value
        parts = []
        if self.path is not None:
            parts.append(self.path)
        if field is not None:
            parts.append(str(field))
        head = ": ".join(parts)
        text = message
        if show_value is None:
            show_value = value is not None
        if show_value:
            r = repr(value)
            if len(r) > 80:
                r = r[:77] + "..."
            text = f"{message} (got {r})"
        full = f"{head}: {text}" if head else text
        super().__init__(" ".join(full.split()))


def require(condition, message, **kwargs):
    """Raise :class:`InputError` with ``message`` unless ``condition`` holds."""
    if not condition:
        raise InputError(message, **kwargs)
