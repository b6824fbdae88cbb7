"""Declared, validated parameters for optimizers and protocols.

An optimizer or protocol declares its parameters once as a mapping of name to :class:`Param`;
:func:`resolve_params` merges user values over the defaults and refuses unknown names, wrong
types and values out of range with an error that names the owner and the parameter.
:func:`parse_value` turns command-line text (``rate=0.1``) into numbers and booleans.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


class ParameterError(ValueError):
    """A parameter is unknown, of the wrong type or out of its range."""


@dataclass(frozen=True)
class Param:
    """One declared parameter.

    Attributes:
        default: value used when none is given; its type (bool, int, float or str) is the
            parameter's type. An int is accepted where a float is declared.
        doc: one sentence saying what the parameter does, with its unit.
        low: smallest allowed value (numbers only), inclusive.
        high: largest allowed value (numbers only), inclusive.
        choices: the allowed values (strings only).
    """

    default: Any
    doc: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] | None = None

    def coerce(self, owner: str, name: str, value: Any) -> Any:
        """Return ``value`` converted to this parameter's type, or raise :class:`ParameterError`."""
        kind = type(self.default)
        where = f"{owner}: parameter {name!r}"
        if kind is bool:
            if not isinstance(value, bool):
                raise ParameterError(f"{where} must be true or false, got {value!r}")
        elif kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                if isinstance(value, float) and value.is_integer():
                    value = int(value)
                else:
                    raise ParameterError(f"{where} must be an integer, got {value!r}")
        elif kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"{where} must be a number, got {value!r}")
            value = float(value)
            if not math.isfinite(value):
                raise ParameterError(f"{where} must be finite, got {value!r}")
        elif kind is str:
            if not isinstance(value, str):
                value = str(value)
        if self.low is not None and value < self.low:
            raise ParameterError(f"{where} must be >= {self.low}, got {value!r}")
        if self.high is not None and value > self.high:
            raise ParameterError(f"{where} must be <= {self.high}, got {value!r}")
        if self.choices is not None and value not in self.choices:
            raise ParameterError(f"{where} must be one of {', '.join(self.choices)}; got {value!r}")
        return value


def resolve_params(owner: str, declared: Mapping[str, Param], given: Mapping[str, Any]) -> dict[str, Any]:
    """Merge ``given`` over the declared defaults, validating every given value.

    Raises:
        ParameterError: for an unknown name (the message lists the known ones) or a bad value.
    """
    unknown = sorted(set(given) - set(declared))
    if unknown:
        known = ", ".join(sorted(declared)) or "none"
        raise ParameterError(f"{owner}: unknown parameter {unknown[0]!r}; known parameters: {known}")
    resolved = {name: param.default for name, param in declared.items()}
    for name, value in given.items():
        resolved[name] = declared[name].coerce(owner, name, value)
    return resolved


def parse_value(text: str) -> bool | int | float | str:
    """Parse command-line text: ``true``/``false`` to bool, then int, then float, else the text."""
    lowered = text.strip().lower()
    if lowered in ("true", "yes", "on"):
        return True
    if lowered in ("false", "no", "off"):
        return False
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            continue
    return text


def parse_assignments(pairs: list[str], what: str) -> dict[str, Any]:
    """Parse ``["key=value", ...]`` into a dict with :func:`parse_value`; ``what`` names the flag."""
    parsed: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise ParameterError(f"{what}: expected key=value, got {pair!r}")
        parsed[key.strip()] = parse_value(value.strip())
    return parsed


def parse_spec(text: str, flag: str = "--protocol") -> tuple[str, dict[str, Any]]:
    """Split ``NAME[:key=value,...]`` (e.g. ``ppo:steps=4096,lr=0.001``) into the name and its parsed parameters.

    Raises:
        ParameterError: no name before the colon, or a pair that is not ``key=value``; the
            message starts with ``flag``.
    """
    name, _, rest = text.strip().partition(":")
    if not name:
        raise ParameterError(f"{flag} {text!r}: missing the name before the parameters (NAME[:key=value,...])")
    return name, parse_assignments([pair for pair in rest.split(",") if pair.strip()], f"{flag} {name}")


def describe_params(declared: Mapping[str, Param]) -> list[tuple[str, str, str]]:
    """(name, default, doc) rows for documentation and ``bench list``."""
    return [(name, repr(param.default), param.doc) for name, param in declared.items()]
