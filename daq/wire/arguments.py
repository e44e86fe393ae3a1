"""Numbers and ranges on the command lines of ``tunnel-sim``, ``daq`` and ``analysis``: one parser for all.

A command-line argument is a trust boundary like a file: ``--speeds 0:inf:1`` must not end in an
``OverflowError`` and ``--speeds 38:50:1e-12`` must not try to build a trillion dwells. Every range-like
argument is read by :func:`parse_values` (``a,b,c`` or ``start:stop:step``, inclusive) and every scalar by
:func:`parse_number`, *before* anything is built: the ends must be finite numbers, the step positive and
finite, the number of values at most ``max_values`` (:data:`MAX_RANGE_VALUES` by default, computed from the
ends and the step before any list exists), every value within the stated bounds. Anything else raises
:class:`ArgumentRangeError` whose message is one line naming the argument, the text and what is allowed.

:func:`values_type` and :func:`number_type` wrap them as ``argparse`` ``type=`` callables, and
:class:`OneLineErrorParser` (the three command lines' parser class) prints an argument error as a single
line ``prog: error: ...`` with exit status 2.

Bottom layer: standard library only.
"""

from __future__ import annotations

import argparse
import math
from typing import Callable, NoReturn

__all__ = ["ArgumentRangeError", "MAX_RANGE_VALUES", "parse_values", "parse_number", "parse_interval", "values_type",
           "number_type", "interval_type", "OneLineErrorParser"]

MAX_RANGE_VALUES = 1000
"""Default largest number of values a range argument may give (the paper's campaign has 5 x 22 = 110 dwells)."""

_MAX_TEXT = 200


class ArgumentRangeError(ValueError):
    """A number or range argument that cannot be used; the message is one line naming it."""


def _show(text: str) -> str:
    return repr(text if len(text) <= _MAX_TEXT else text[:_MAX_TEXT] + "...")


def _bounds(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool, unit: str) -> str:
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    text = f"{left}{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}{right}"
    return f"{text} {unit}".rstrip()


def _number(token: str, what: str, text: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise ArgumentRangeError(f"{what} {_show(text)}: {_show(token.strip())} is not a number") from None
    if not math.isfinite(value):
        raise ArgumentRangeError(f"{what} {_show(text)}: {token.strip()} is not a finite number")
    return value


def _check_within(value: float, what: str, text: str, lo: float | None, hi: float | None, lo_open: bool,
                  hi_open: bool, unit: str) -> None:
    bad_lo = lo is not None and (value <= lo if lo_open else value < lo)
    bad_hi = hi is not None and (value >= hi if hi_open else value > hi)
    if bad_lo or bad_hi:
        raise ArgumentRangeError(f"{what} {_show(text)}: {value:g} is outside the allowed range "
                                 f"{_bounds(lo, hi, lo_open, hi_open, unit)}")


def parse_number(text: str, what: str, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
                 hi_open: bool = False, unit: str = "") -> float:
    """One finite number within ``lo (<|<=) value (<|<=) hi``.

    Parameters
    ----------
    text : str
        The argument as typed.
    what : str
        Its name for the message (``"--duration"``).
    lo, hi : float, optional
        Bounds (None: unbounded on that side; the value must still be finite).
    lo_open, hi_open : bool
        Exclude the bound itself.
    unit : str
        Unit of the bounds, for the message.

    Raises
    ------
    ArgumentRangeError
    """
    value = _number(str(text), what, str(text))
    _check_within(value, what, str(text), lo, hi, lo_open, hi_open, unit)
    return value


def parse_values(text: str, what: str, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
                 hi_open: bool = False, unit: str = "", max_values: int = MAX_RANGE_VALUES) -> tuple[float, ...]:
    """The values of ``"a,b,c"`` or ``"start:stop:step"`` (stop included when the step lands on it).

    Parameters
    ----------
    text : str
        The argument as typed.
    what : str
        Its name for the message (``"--speeds"``).
    lo, hi, lo_open, hi_open, unit
        Bounds every value must respect (see :func:`parse_number`).
    max_values : int
        Largest number of values accepted; a ``start:stop:step`` range is counted from its ends and step
        before any value is generated.

    Returns
    -------
    tuple of float
        In the order given (a range: ascending).

    Raises
    ------
    ArgumentRangeError
        Empty, not numbers, non-finite ends or step, step <= 0, stop < start, more than ``max_values``
        values, or a value outside the bounds.
    """
    text = str(text)
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise ArgumentRangeError(f"{what} {_show(text)}: a range is start:stop:step (three numbers)")
        start, stop, step = (_number(p, what, text) for p in parts)
        if not step > 0.0:
            raise ArgumentRangeError(f"{what} {_show(text)}: the step must be positive, got {step:g}")
        if stop < start:
            raise ArgumentRangeError(f"{what} {_show(text)}: stop {stop:g} is below start {start:g}")
        count = (stop - start) / step  # finite: finite ends, a positive finite step (may be huge)
        if not count + 1.0 <= max_values:
            raise ArgumentRangeError(f"{what} {_show(text)}: gives {count + 1.0:.3g} values, more than the "
                                     f"{max_values} allowed (use a larger step)")
        n = int(math.floor(count + 1e-9)) + 1
        values = tuple(start + i * step for i in range(n))
    else:
        tokens = [p for p in text.split(",") if p.strip()]
        if not tokens:
            raise ArgumentRangeError(f"{what} {_show(text)}: expected 'a,b,c' or 'start:stop:step'")
        if len(tokens) > max_values:
            raise ArgumentRangeError(f"{what} {_show(text)}: {len(tokens)} values, more than the {max_values} allowed")
        values = tuple(_number(p, what, text) for p in tokens)
    for v in values:
        _check_within(v, what, text, lo, hi, lo_open, hi_open, unit)
    return values


def parse_interval(text: str, what: str, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
                   hi_open: bool = False, unit: str = "") -> tuple[float, float]:
    """``"LO:HI"`` or ``"LO,HI"``: two finite numbers with ``LO < HI``, both within the bounds.

    Raises
    ------
    ArgumentRangeError
    """
    text = str(text)
    parts = text.replace(":", ",").split(",")
    if len(parts) != 2:
        raise ArgumentRangeError(f"{what} {_show(text)}: expected LO:HI (two numbers)")
    a, b = (_number(p, what, text) for p in parts)
    if not a < b:
        raise ArgumentRangeError(f"{what} {_show(text)}: LO {a:g} must be below HI {b:g}")
    for v in (a, b):
        _check_within(v, what, text, lo, hi, lo_open, hi_open, unit)
    return a, b


def _argparse_type(parse: Callable[[str], object], name: str, what: str) -> Callable[[str], object]:
    def convert(text: str) -> object:
        try:
            return parse(text)
        except ArgumentRangeError as exc:  # argparse names the argument itself
            raise argparse.ArgumentTypeError(str(exc).removeprefix(f"{what} ")) from None

    convert.__name__ = name  # argparse names the type in some messages
    return convert


def values_type(what: str, lo: float | None = None, hi: float | None = None, **kwargs) -> Callable[[str], object]:
    """An ``argparse`` ``type=`` giving :func:`parse_values` (text, what, lo, hi, ...)."""
    return _argparse_type(lambda text: parse_values(text, what, lo, hi, **kwargs), "values", what)


def interval_type(what: str, lo: float | None = None, hi: float | None = None, **kwargs) -> Callable[[str], object]:
    """An ``argparse`` ``type=`` giving :func:`parse_interval` (text, what, lo, hi, ...)."""
    return _argparse_type(lambda text: parse_interval(text, what, lo, hi, **kwargs), "interval", what)


def number_type(what: str, lo: float | None = None, hi: float | None = None, **kwargs) -> Callable[[str], object]:
    """An ``argparse`` ``type=`` giving :func:`parse_number` (text, what, lo, hi, ...)."""
    return _argparse_type(lambda text: parse_number(text, what, lo, hi, **kwargs), "number", what)


class OneLineErrorParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose usage errors are one line on stderr and exit status 2.

    Its subparsers are of the same class (``add_subparsers`` uses the parent's class), so one change at the
    root covers every subcommand.
    """

    def error(self, message: str) -> NoReturn:
        line = " ".join(str(message).split())
        self.exit(2, f"{self.prog}: error: {line} (see {self.prog} --help)\n")
