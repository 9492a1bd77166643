"""Strict-schema helpers shared by every reader of our files (maps, plans, mission files):
unknown keys are errors that suggest the nearest known key, numbers are finite and in range.

Each helper returns a one-line reason (or raises `SchemaError` with one); the reader adds the
file and the field.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Iterable

SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")


class SchemaError(ValueError):
    """`field: reason`, one line; the reader prefixes the file."""

    def __init__(self, field: str, reason: str):
        self.field, self.reason = field, reason
        super().__init__(f"{field}: {reason}" if field else reason)


def suggestion(key: str, known: Iterable[str]) -> str:
    """'did you mean X?' for the closest known key, else the list of known keys."""
    known = sorted(known)
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
    if close:
        return f"did you mean {close[0]}?"
    return f"expected one of: {', '.join(known)}" if known else "no keys allowed here"


def check_keys(doc: dict, known: Iterable[str], prefix: str = "") -> None:
    """Raise SchemaError for the first key of `doc` that is not in `known`."""
    known = set(known)
    for key, value in doc.items():
        if key in known:
            continue
        is_table = isinstance(value, dict) or (
            isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value))
        what = "unknown table" if is_table else "unknown key"
        raise SchemaError(f"{prefix}{key}", f"{what}; {suggestion(key, known)}")


def _fmt(v) -> str:
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) > 10**15:
        return f"an integer of {len(str(abs(v)))} digits"
    return f"{v!r}"


def number(v, field: str, *, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False, integer: bool = False, unit: str = "") -> float:
    """A finite number (int or float, not bool) in [lo, hi] ((lo, hi] with lo_open); ints
    of any size are compared before conversion, so a 300-digit integer is refused cleanly."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SchemaError(field, f"expected {'an integer' if integer else 'a number'}, got {_fmt(v)}")
    if isinstance(v, float) and not math.isfinite(v):
        raise SchemaError(field, f"non-finite number {v!r}: must be finite")
    if integer and not isinstance(v, int):
        if not float(v).is_integer():
            raise SchemaError(field, f"expected an integer, got {v!r}")
    u = f" {unit}" if unit else ""
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise SchemaError(field, f"must be {'>' if lo_open else '>='} {lo:g}{u}, got {_fmt(v)}")
    if hi is not None and v > hi:
        raise SchemaError(field, f"must be <= {hi:g}{u}, got {_fmt(v)}")
    return float(v)


def safe_name(v, field: str) -> str:
    """A name used in file names: letters, digits, '.', '_', '-', not starting with '.' or
    '-', at most 64 characters (so it can never leave an output directory)."""
    if not isinstance(v, str) or not SAFE_NAME.fullmatch(v) or v in (".", ".."):
        raise SchemaError(field, f"{v!r} is not a usable name (letters, digits, '.', '_', '-';"
                                 " starting with a letter or digit; at most 64 characters)")
    return v
