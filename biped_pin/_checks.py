"""Argument checks at the door of the public API (``biped_pin.__all__``'s functions).

One decorator, :func:`door`, states what each parameter must be, next to the function:

* a class, a union of classes or a tuple (``None`` in it: may be None) — the object's type,
  else ``TypeError`` naming the parameter and the expected type (``analyse_gait("x", gait)``
  fails at the door, not with an AttributeError from inside);
* :data:`PATH`, :data:`NUMBER`, :data:`INTEGER`, :data:`FLAG` — a file path, a real number or an
  integer (numpy scalars included, passed on as a Python float or int), a bool;
* a :class:`~biped_pin.ranges.Range` — a number in the range of the same quantity on the command
  line (integer ranges: a whole number of an integer type, ``2.5``, ``"3"`` and ``True`` are
  TypeErrors), passed on as a Python int or float; outside it an
  :class:`~biped_pin.errors.ArgumentError` stating the range.

Only the arguments given are checked (defaults are the function's own), so the decorator costs
one ``Signature.bind`` per call.
"""

from __future__ import annotations

import functools
import inspect
import numbers
import os
import types
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from biped_pin.errors import ArgumentError
from biped_pin.ranges import Range

F = TypeVar("F", bound=Callable[..., Any])


class _Kind:
    """A kind of value that is not one class: a path, a real number, a flag."""

    def __init__(self, name: str, test: Callable[[object], bool], convert: Callable[[Any], Any]) -> None:
        self.name, self.test, self.convert = name, test, convert


def _is_bool(value: object) -> bool:
    return isinstance(value, (bool, np.bool_))


#: A file path: ``str`` or ``os.PathLike``.
PATH = _Kind("a path (str or os.PathLike)", lambda v: isinstance(v, (str, os.PathLike)), lambda v: v)
#: A real number (int, float or a numpy scalar; not a bool), passed on as a float.
NUMBER = _Kind("a real number", lambda v: isinstance(v, numbers.Real) and not _is_bool(v), float)
#: A whole number of an integer type (int or a numpy integer; not a bool), passed on as an int.
INTEGER = _Kind("an integer", lambda v: isinstance(v, numbers.Integral) and not _is_bool(v), int)
#: True or False (numpy's bool included), passed on as a bool.
FLAG = _Kind("True or False", _is_bool, bool)


def _type_name(expected: Any) -> str:
    if isinstance(expected, _Kind):
        return expected.name
    if isinstance(expected, types.UnionType):
        expected = expected.__args__
    if isinstance(expected, tuple):
        names = [_type_name(e) for e in expected]
        return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1]
    return "None" if expected is None else expected.__name__


def _accepts(expected: Any, value: object) -> bool:
    if isinstance(expected, tuple):
        return any(_accepts(e, value) for e in expected)
    if expected is None:
        return value is None
    if isinstance(expected, _Kind):
        return expected.test(value)
    return isinstance(value, expected)


def check(where: str, name: str, value: Any, expected: Any) -> Any:
    """``value`` when it is what ``expected`` describes (a Range's number as int or float); else raises.

    Raises:
        TypeError: ``value`` is not of the expected type (names ``where``, ``name`` and the type).
        ArgumentError: ``value`` is a number outside the Range ``expected``.
    """
    if isinstance(expected, Range):
        integer = isinstance(value, numbers.Integral) and not _is_bool(value)
        if not (integer if expected.integer else NUMBER.test(value)):
            kind = "an integer" if expected.integer else "a real number"
            raise TypeError(f"{where}: {name} must be {kind} in {expected.text()}, got {_shown(value)}")
        value = int(value) if expected.integer else float(value)
        reason = expected.violation(value)
        if reason is not None:
            raise ArgumentError(f"{where}: {name} {reason} ({expected.what})")
        return value
    if not _accepts(expected, value):
        raise TypeError(f"{where}: {name} must be {_type_name(expected)}, got {_shown(value)}")
    if isinstance(expected, _Kind):
        return expected.convert(value)
    nested = [e for e in (expected if isinstance(expected, tuple) else ()) if isinstance(e, _Kind)]
    return next((k.convert(value) for k in nested if k.test(value)), value)


def _shown(value: object) -> str:
    text = repr(value)
    return f"{type(value).__name__} {text if len(text) <= 60 else text[:57] + '...'}"


def door(**expected: Any) -> Callable[[F], F]:
    """Decorator: checks the named parameters of a public function on every call (see the module docstring)."""

    def decorate(func: F) -> F:
        signature = inspect.signature(func)
        unknown = set(expected) - set(signature.parameters)
        if unknown:
            raise TypeError(f"door() of {func.__name__} names no such parameter: {sorted(unknown)}")
        where = f"{func.__name__}()"

        @functools.wraps(func)
        def checked(*args: Any, **kwargs: Any) -> Any:
            try:
                bound = signature.bind(*args, **kwargs)
            except TypeError as e:
                raise TypeError(f"{where}: {e}") from None
            for name, rule in expected.items():
                if name in bound.arguments:
                    bound.arguments[name] = check(where, name, bound.arguments[name], rule)
            return func(*bound.args, **bound.kwargs)

        return checked  # type: ignore[return-value]

    return decorate
