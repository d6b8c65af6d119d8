"""The one-line error text every command and service reports."""
from __future__ import annotations


def one_line(exc: BaseException) -> str:
    """First line of ``str(exc)``, or the exception's type name when it has no text."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
