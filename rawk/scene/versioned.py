"""The base of the scene objects: validated fields and version stamps.

Every object stamps ``version`` from one global counter on each change, so the renderer
can tell what changed since the last frame by comparing integers.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from rawk.scene.values import FieldError, Invalid, suggest

# One counter for every object: a later change always has a larger version.
_stamps = itertools.count(1)
_last_stamp = 0


def next_stamp() -> int:
    """A new version, larger than every one before."""
    global _last_stamp
    _last_stamp = next(_stamps)
    return _last_stamp


def last_stamp() -> int:
    """The newest version stamped on any object: unchanged means nothing anywhere changed."""
    return _last_stamp


class Versioned:
    """Validated fields, each assignment stamping ``version`` from a global counter.

    Subclasses list their fields in ``_fields`` (name -> validator) and may check
    relations between fields in ``_check``. Assigning anything else is an error, so a
    misspelt field name cannot be silently ignored.
    """

    _fields: ClassVar[dict[str, Callable[[Any], Any]]] = {}
    version: int

    def __init__(self, **values: Any):
        object.__setattr__(self, "version", 0)
        self.update(**values)

    def __setattr__(self, name: str, value: Any) -> None:
        if name.startswith("_"):
            object.__setattr__(self, name, value)
        else:
            self.update(**{name: value})

    def update(self, **values: Any) -> None:
        """Set several fields at once (validated together, one version stamp)."""
        owner = type(self).__name__
        for name in values:
            if name not in self._fields:
                raise AttributeError(f"{owner} has no settable field '{name}'"
                                     f"{suggest(name, self._fields)}")
        new = {}
        field = ""
        try:
            for name, value in values.items():
                field = name
                new[name] = self._fields[name](value)
            self._check({**{k: getattr(self, k) for k in self._fields if k not in new}, **new}
                        if len(new) < len(self._fields) else new)
        except Invalid as e:
            raise FieldError(owner, e.field or field, e.what, e.suffix) from None
        for name, value in new.items():
            object.__setattr__(self, name, value)
        object.__setattr__(self, "version", next_stamp())

    def _check(self, values: dict[str, Any]) -> None:
        """Check relations between fields; raise Invalid(..., field=name) if broken."""

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={getattr(self, k)!r}" for k in self._fields
                           if not isinstance(getattr(self, k), np.ndarray))
        return f"{type(self).__name__}({fields})"
