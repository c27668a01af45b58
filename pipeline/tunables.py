"""Range checks declared next to a config dataclass's field, read by the field's checker and by
the configuration's parsers (``device/config.py``): one declaration of what a value may be.

    from pipeline.tunables import check_ranges, tunable

    @dataclass(frozen=True)
    class FooConfig:
        radius_px: float | None = tunable(24.0, gt=0)   # > 0 px, or None
        bins: int = tunable(8, ge=2, le=16)
        window: int = tunable(9, ge=1, odd=True)

        def __post_init__(self) -> None:
            check_ranges(self)  # ValueError "bins = 20: expected an integer from 2 to 16"

The field's type (its annotation) is the rest of the declaration: ``int``, ``float``, ``bool``,
``str``, ``Path``, ``X | None``, tuples and ``Literal[...]`` choices. A ``None`` value passes every
range (the annotation says whether None is allowed). This module imports nothing heavy, so the
configuration can read it without numba or OpenCV.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

#: the metadata key of a field's :class:`Range`
RANGE = "range"


@dataclass(frozen=True)
class Range:
    """Bounds of a number (or of each number of a tuple): ``ge <= x``, ``gt < x``, ``x <= le``,
    ``x < lt``, and ``odd`` for an odd integer. None: no bound. ``unit`` is said after the
    bounds (``"a number from 0.3 to 3 m"``)."""

    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    odd: bool = False
    unit: str = ""

    def holds(self, x: Any) -> bool:
        """Whether ``x`` (a number, or a tuple of numbers) is within the bounds."""
        if isinstance(x, tuple | list):
            return all(self.holds(v) for v in x)
        if isinstance(x, str | bool) or not isinstance(x, int | float):
            return True  # not a number: the type is checked elsewhere
        if isinstance(x, float) and not math.isfinite(x):
            return False
        return (
            (self.ge is None or x >= self.ge)
            and (self.gt is None or x > self.gt)
            and (self.le is None or x <= self.le)
            and (self.lt is None or x < self.lt)
            and (not self.odd or (isinstance(x, int) and x % 2 == 1))
        )

    def describe(self, noun: str = "number") -> str:
        """``"a positive number"``, ``"an integer from 2 to 16"``, ``"an odd integer >= 1"``..."""
        text = self._bounds(noun)
        return f"{text} {self.unit}" if self.unit else text

    def _bounds(self, noun: str) -> str:

        def num(v: float) -> str:
            return f"{v:g}"

        if self.odd:
            noun = f"odd {noun}"
        article = "an" if noun[0] in "aeiou" else "a"
        if self.gt == 0 and self.ge is None and self.le is None and self.lt is None:
            return f"a positive {noun}"
        lo = f">= {num(self.ge)}" if self.ge is not None else None
        lo = f"> {num(self.gt)}" if self.gt is not None else lo
        hi = f"<= {num(self.le)}" if self.le is not None else None
        hi = f"< {num(self.lt)}" if self.lt is not None else hi
        if self.ge is not None and self.le is not None:
            return f"{article} {noun} from {num(self.ge)} to {num(self.le)}"
        parts = [p for p in (lo, hi) if p]
        return f"{article} {noun} " + " and ".join(parts) if parts else f"{article} {noun}"


def tunable(
    default: Any = dataclasses.MISSING,
    *,
    default_factory: Any = dataclasses.MISSING,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    odd: bool = False,
    unit: str = "",
) -> Any:
    """A dataclass field with its :class:`Range` in ``metadata["range"]``."""
    meta = {RANGE: Range(ge=ge, gt=gt, le=le, lt=lt, odd=odd, unit=unit)}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def field_range(f: dataclasses.Field) -> Range | None:
    """The field's declared :class:`Range`, or None."""
    return f.metadata.get(RANGE)


def check_ranges(obj: Any) -> None:
    """Raise ValueError for the first field of the dataclass ``obj`` outside its declared range.

    Raises
    ------
    ValueError
        ``"<field> = <value>: expected <range>"``.
    """
    for f in dataclasses.fields(obj):
        r = field_range(f)
        value = getattr(obj, f.name)
        if r is None or value is None or r.holds(value):
            continue
        noun = "integer" if str(f.type).startswith("int") or r.odd else "number"
        raise ValueError(f"{f.name} = {value!r}: expected {r.describe(noun)}")


__all__ = ["RANGE", "Range", "check_ranges", "field_range", "tunable"]
