"""Shared input validators: one job, turn a user's value into a checked number or array.

Every public function of labkit that takes numbers from a user (a student's answer, a
parameter, an option) passes them through these, in the way python-control's ``_ssmatrix``
turns anything matrix-like into one checked array. Each validator

- accepts the spellings a notebook produces for the same value (Python and NumPy numbers, 0-d
  arrays, lists, NumPy arrays, pandas Series/Index, SymPy numbers and matrices of numbers);
- refuses, with an :class:`InputError` that names the argument, says what would be right and
  shows (a short form of) what it got: text, ``True``/``False``, ``None``, complex values where
  a real is needed, numbers with an uncertainty, NaN and infinity, values outside the bounds,
  the wrong shape, integers too large for a float;
- never evaluates text as code or as a number (``"0.1"`` is refused, not parsed), and never
  lets a NumPy warning or a raw library exception through.

:class:`InputError` is both a ``ValueError`` and a ``TypeError``, so callers written for
either keep working; a module with an error type of its own (``FitError``, ``AnswerError``)
validates inside ``with validate.raising(FitError):`` (or decorates its function with it).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterable, Iterator, Mapping
from numbers import Complex, Integral, Real
from typing import Any

import numpy as np

__all__ = [
    "InputError",
    "describe",
    "real",
    "positive",
    "count",
    "array",
    "real_array",
    "choice",
    "instance",
    "raising",
]


class InputError(ValueError, TypeError):
    """A value given to labkit is not what the function needs; the message says what is."""


_MAX_SHOWN = 80  # characters of a value's repr quoted in a message


def describe(value: Any) -> str:
    """A short description of ``value`` for an error message: its repr (shortened) and type.

    Integers too long to print are given by their number of digits; a repr that raises is
    replaced by the type name.
    """
    if isinstance(value, int) and not isinstance(value, bool):
        digits = len(str(abs(value))) if abs(value) < 10**1000 else None
        if digits is None or digits > 30:
            return f"an integer of {'more than 1000' if digits is None else digits} digits"
    try:
        text = repr(value)
    except Exception:  # a broken __repr__ must not hide the real message
        return f"a {type(value).__name__}"
    text = " ".join(text.split())
    if len(text) > _MAX_SHOWN:
        text = text[: _MAX_SHOWN - 3] + "..."
    return f"{text} of type {type(value).__name__}"


def _in_unit(unit: str) -> str:
    return f" in {unit}" if unit else ""


def _is_uncertain(value: Any) -> bool:
    return hasattr(value, "nominal_value") and hasattr(value, "std_dev")


def _type_hint(value: Any, name: str) -> str:
    """Why a value of the wrong kind is wrong, and the likely fix."""
    if isinstance(value, str | bytes):
        return ": text is not a number; compute the value (or type the number without quotes)"
    if isinstance(value, bool | np.bool_):
        return ": True/False is not a number here"
    if value is None or value is Ellipsis:
        return ": give a value"
    if _is_uncertain(value):
        short = name.rsplit(".", 1)[-1].split(" ", 1)[0]
        return (f"; a number with an uncertainty is not a parameter value: pass its nominal "
                f"value, {short}=x.n (or x.nominal_value)")
    if isinstance(value, Complex) and not isinstance(value, Real):
        return ": a complex value has no meaning here; give a real number"
    if isinstance(value, np.ndarray | list | tuple) or hasattr(value, "__array__"):
        return ": give one number, not several"
    return ""


def real(
    value: Any,
    name: str,
    *,
    unit: str = "",
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    hint: str = "",
) -> float:
    """``value`` as a finite real ``float`` within optional bounds.

    Parameters
    ----------
    value : real number
        A Python or NumPy real number, a 0-d array of one, or a SymPy number without symbols.
    name : str
        What to call the value in messages (an argument name, ``"PendulumParams.m1 (...)"``).
    unit : str, optional
        Its unit, named in the messages (for example ``"kg"``).
    low, high : float, optional
        Bounds; ``None`` for none.
    low_open, high_open : bool, optional
        Whether the bounds are strict (``> low``, ``< high``) rather than ``>=``, ``<=``.
    hint : str, optional
        Added to a bound's message after the unit (for example ``" (a damping cannot be
        negative)"``).

    Returns
    -------
    float

    Raises
    ------
    InputError
        For anything else: text, bool, None, complex, a number with an uncertainty, arrays of
        several numbers, NaN, infinity, an integer too large for a float, a value outside the
        bounds. The message names ``name``, the unit and the value.
    """
    if isinstance(value, np.ndarray) and value.shape == () and value.dtype.kind in "iuf":
        value = value[()]
    if isinstance(value, bool | np.bool_) or not isinstance(value, Real):
        raise InputError(f"{name} must be a real number{_in_unit(unit)}, got "
                         f"{describe(value)}{_type_hint(value, name)}")
    try:
        out = float(value)
    except (OverflowError, TypeError, ValueError):
        raise InputError(f"{name} must be a finite number{_in_unit(unit)}, got "
                         f"{describe(value)}: too large for a float") from None
    if not math.isfinite(out):
        raise InputError(f"{name} must be a finite number{_in_unit(unit)}, got {out!r}")
    too_low = low is not None and (out <= low if low_open else out < low)
    too_high = high is not None and (out >= high if high_open else out > high)
    if too_low or too_high:
        parts = []
        if low is not None:
            parts.append(f"{'>' if low_open else '>='} {low:g}")
        if high is not None:
            parts.append(f"{'<' if high_open else '<='} {high:g}")
        raise InputError(f"{name} must be {' and '.join(parts)}{' ' + unit if unit else ''}"
                         f"{hint}, got {out!r}")
    return out


def positive(value: Any, name: str, *, unit: str = "", high: float | None = None,
             hint: str = "") -> float:
    """``value`` as a finite ``float > 0`` (and ``<= high`` if given); see :func:`real`."""
    return real(value, name, unit=unit, low=0.0, low_open=True, high=high, hint=hint)


def count(value: Any, name: str, *, low: int = 0, high: int | None = None,
          what: str = "") -> int:
    """``value`` as an ``int`` count, ``low <= value <= high``.

    Python and NumPy integers are taken as they are, a float only when it is a whole number
    (``3.0``); bool, text and fractions are refused. ``what`` says what is counted (for the
    message, e.g. ``"samples"``).
    """
    counted = f" (the number of {what})" if what else ""
    if isinstance(value, np.ndarray) and value.shape == () and value.dtype.kind in "iuf":
        value = value[()]
    if isinstance(value, bool | np.bool_) or not isinstance(value, Real):
        raise InputError(f"{name}{counted} must be a whole number, got "
                         f"{describe(value)}{_type_hint(value, name)}")
    if not isinstance(value, Integral):
        number = float(value)
        if not (math.isfinite(number) and number.is_integer()):
            raise InputError(f"{name}{counted} must be a whole number, got {describe(value)}")
        value = int(number)
    out = int(value)
    if out < low or (high is not None and out > high):
        bound = f">= {low}" + (f" and <= {high}" if high is not None else "")
        raise InputError(f"{name}{counted} must be {bound}, got "
                         f"{out if abs(out) < 10**30 else describe(out)}")
    return out


def _shape_text(shape: tuple[int | None, ...]) -> str:
    inner = ", ".join("n" if s is None else str(s) for s in shape)
    return f"({inner},)" if len(shape) == 1 else f"({inner})"


def _element(value: Any, name: str, index: tuple[int, ...], complex_ok: bool) -> complex:
    """One entry of an object array as a Python number, or an InputError naming it."""
    where = f"{name}[{', '.join(map(str, index))}]" if index else name
    if isinstance(value, bool | np.bool_) or isinstance(value, str | bytes) or value is None:
        raise InputError(f"{where} must be a number, got {describe(value)}"
                         f"{_type_hint(value, where)}")
    if _is_uncertain(value):
        raise InputError(f"{where} is a number with an uncertainty: give plain numbers (the "
                         "nominal values, x.n or uncertainties.unumpy.nominal_values)")
    if isinstance(value, list | tuple | np.ndarray):
        raise InputError(f"{where} must be a number, got {describe(value)}: rows of different "
                         "lengths, or a list inside a list?")
    free = getattr(value, "free_symbols", None)
    if free:
        raise InputError(f"{where} still contains the symbols "
                         f"{', '.join(sorted(map(str, free)))}: substitute numbers")
    z = None
    try:
        if isinstance(value, Real):
            return float(value)
        if isinstance(value, Complex) or getattr(value, "is_number", False):
            z = complex(value)
    except (OverflowError, TypeError, ValueError):
        raise InputError(f"{where} must be a finite number, got {describe(value)}") from None
    if z is None:
        raise InputError(f"{where} must be a number, got {describe(value)}")
    if not complex_ok and z.imag != 0:
        raise InputError(f"{where} is complex ({z!r}): it must be real")
    return z if complex_ok else z.real


def array(
    value: Any,
    name: str,
    *,
    shape: tuple[int | None, ...] | None = None,
    unit: str = "",
    complex_ok: bool = False,
    finite: bool = True,
    min_size: int = 0,
    max_abs: float | None = None,
) -> np.ndarray:
    """``value`` as a new NumPy array of real (``float64``) or complex numbers.

    Parameters
    ----------
    value : array_like
        Nested lists or tuples, a NumPy array, a pandas Series or Index, a SymPy Matrix of
        numbers, or a number (for a 0-d ``shape``).
    name : str
        The argument's name for messages.
    shape : tuple of int or None, optional
        The required shape; ``None`` in a position accepts any length there (``(None,)`` is a
        1-D array of any length). Default: any shape.
    unit : str, optional
        Unit of the entries, for messages.
    complex_ok : bool, optional
        Allow complex entries (returned as ``complex128``). Otherwise an array with a nonzero
        imaginary part is refused, and one whose imaginary parts are all exactly 0 is taken
        as real.
    finite : bool, optional
        Refuse NaN and infinite entries (default True).
    min_size : int, optional
        The fewest entries allowed.
    max_abs : float, optional
        The largest magnitude an entry may have (in ``unit``), for values whose plausible
        size is known; default no bound.

    Returns
    -------
    numpy.ndarray
        ``float64`` (or ``complex128`` with ``complex_ok``), never a view of ``value``.

    Raises
    ------
    InputError
        Text, bool, None, dicts, ragged lists, dates, numbers with uncertainties, symbols,
        complex entries, non-finite entries, the wrong shape, too few entries or entries
        beyond ``max_abs``; the message names ``name`` (and the first bad entry).
    """
    kind = "complex" if complex_ok else "real"
    want = f"an array of {kind} numbers{_in_unit(unit)}"
    if shape is not None:
        want += f" of shape {_shape_text(shape)}"
    if value is None or value is Ellipsis or isinstance(value, str | bytes | bool | np.bool_
                                                          | Mapping | set | frozenset):
        raise InputError(f"{name} must be {want}, got {describe(value)}"
                         f"{_type_hint(value, name) if not isinstance(value, Mapping) else ''}")
    if hasattr(value, "tolist") and type(value).__module__.startswith("sympy"):
        value = value.tolist()  # a SymPy Matrix
    elif isinstance(value, Iterable) and not isinstance(value, np.ndarray | list | tuple) and \
            not hasattr(value, "__array__") and not hasattr(value, "__len__"):
        raise InputError(f"{name} must be {want}, got {describe(value)}: make it a list first")
    try:
        with np.errstate(all="ignore"):
            # lists element by element, so that True/False or text inside is not converted
            arr = np.array(value, dtype=object if isinstance(value, list | tuple) else None,
                           copy=True)
    except (ValueError, TypeError, OverflowError, RecursionError):
        raise InputError(f"{name} must be {want}, got {describe(value)}, which is not a "
                         "rectangular array of numbers (rows of different lengths?)") from None
    dkind = arr.dtype.kind
    why = {"b": "True/False values", "U": "text", "S": "text (bytes)", "M": "dates",
           "m": "time differences (timedelta64: convert to seconds)", "V": "records"}
    if dkind in why:
        raise InputError(f"{name} must be {want}, got {why[dkind]}: {describe(value)}")
    if dkind == "O" and arr.ndim == 0 and not isinstance(value, Complex):
        raise InputError(f"{name} must be {want}, got {describe(value)}"
                         f"{_type_hint(value, name)}")
    with np.errstate(all="ignore"):
        if dkind == "O":
            out = np.empty(arr.shape, dtype=complex if complex_ok else float)
            for index in np.ndindex(*arr.shape):
                out[index] = _element(arr[index], name, index, complex_ok)
            arr = out
        elif dkind == "c" and not complex_ok:
            bad = np.flatnonzero(arr.imag.ravel() != 0)
            if bad.size:
                index = np.unravel_index(int(bad[0]), arr.shape) if arr.ndim else ()
                where = f"{name}[{', '.join(map(str, index))}]" if arr.ndim else name
                raise InputError(f"{name} must be {want}; {where} is complex "
                                 f"({complex(arr[index])!r})")
            arr = arr.real.astype(float)
        else:
            arr = arr.astype(complex if complex_ok else float)
    if shape is not None:
        fits = arr.ndim == len(shape) and all(
            s is None or s == n for s, n in zip(shape, arr.shape, strict=False))
        if not fits:
            raise InputError(f"{name} must have shape {_shape_text(shape)}, got shape "
                             f"{arr.shape}")
    if arr.size < min_size:
        raise InputError(f"{name} must have at least {min_size} entr"
                         f"{'y' if min_size == 1 else 'ies'}, got {arr.size}")
    if finite:
        bad = np.flatnonzero(~np.isfinite(arr.ravel()))
        if bad.size:
            index = np.unravel_index(int(bad[0]), arr.shape) if arr.ndim else ()
            where = f"{name}[{', '.join(map(str, index))}]" if arr.ndim else name
            raise InputError(f"{name} must be finite: {where} is {arr[index].item()!r}"
                             f"{' (and ' + str(bad.size - 1) + ' more)' if bad.size > 1 else ''}")
    if max_abs is not None and arr.size:
        with np.errstate(all="ignore"):
            big = np.flatnonzero(~(np.abs(arr.ravel()) <= max_abs))
        if big.size:
            index = np.unravel_index(int(big[0]), arr.shape) if arr.ndim else ()
            where = f"{name}[{', '.join(map(str, index))}]" if arr.ndim else name
            raise InputError(f"{name} must have entries of at most {max_abs:g}"
                             f"{' ' + unit if unit else ''} in magnitude: {where} is "
                             f"{arr[index].item()!r} (a unit slip?)")
    return arr


def real_array(value: Any, name: str, *, shape: tuple[int | None, ...] | None = None,
               unit: str = "", finite: bool = True, min_size: int = 0,
               max_abs: float | None = None) -> np.ndarray:
    """``value`` as a new ``float64`` array; :func:`array` without complex entries."""
    return array(value, name, shape=shape, unit=unit, finite=finite, min_size=min_size,
                 max_abs=max_abs)


def choice(value: Any, name: str, options: Iterable[str]) -> str:
    """``value`` as one of ``options``, ignoring case and runs of spaces.

    Returns the option as spelled in ``options``; anything else (a non-string, an unknown
    word) raises an :class:`InputError` that lists the options.
    """
    options = list(options)
    listed = ", ".join(map(repr, options))
    if not isinstance(value, str):
        raise InputError(f"{name} must be one of {listed} (text in quotes), got "
                         f"{describe(value)}")
    keys = {" ".join(o.lower().split()): o for o in options}
    found = keys.get(" ".join(value.lower().split()))
    if found is None:
        raise InputError(f"{name} must be one of {listed}, got {value!r}")
    return found


def instance(value: Any, name: str, cls: type | tuple[type, ...], *, hint: str = "") -> Any:
    """``value`` itself if it is an instance of ``cls``, else an :class:`InputError`."""
    if not isinstance(value, cls):
        names = (" or ".join(c.__name__ for c in cls) if isinstance(cls, tuple)
                 else cls.__name__)
        raise InputError(f"{name} must be a {names}{hint}, got {describe(value)}")
    return value


@contextlib.contextmanager
def raising(error: type[Exception]) -> Iterator[None]:
    """Re-raise an :class:`InputError` of the block as ``error`` with the same message.

    For a module whose callers catch its own exception type: ``with validate.raising(FitError):
    n = validate.count(...)``. Also usable as a decorator (``@validate.raising(AnswerError)``).
    Other exceptions pass unchanged.
    """
    try:
        yield
    except InputError as exc:
        raise error(str(exc)) from None
