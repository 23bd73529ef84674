"""Unit handling at the boundary between users and FMUs.

FMUs declare Modelica unit strings ("Pa", "N.s/m2", "m3"); users may give a bare number (taken in
the declared unit) or a quantity with its own unit ("4.928 MPa", (80, "mm")). pint does the algebra;
this module only translates Modelica's unit syntax to pint's.
"""

from __future__ import annotations

import re
from functools import lru_cache

import pint

from .errors import InputError

_REGISTRY = pint.UnitRegistry()
_POWER = re.compile(r"([A-Za-z]+)(-?\d+)")


@lru_cache(maxsize=256)
def modelica_to_pint(unit: str) -> str:
    """'N.s/m2' -> 'N*s/m**2'; '1' and '' mean dimensionless."""
    if unit in ("", "1"):
        return "dimensionless"
    return _POWER.sub(r"\1**\2", unit.replace(".", "*"))


def to_unit(value, target_unit: str, *, name: str = "value", source: str | None = None) -> float:
    """Convert a number, a 'value unit' string or a (value, unit) pair to ``target_unit`` (Modelica syntax)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    try:
        if isinstance(value, str):
            quantity = _REGISTRY.Quantity(value)
        elif isinstance(value, (tuple, list)) and len(value) == 2:
            quantity = _REGISTRY.Quantity(float(value[0]), modelica_to_pint(str(value[1])))
        else:
            raise InputError(f"expected a number or a quantity with a unit, got {value!r}", source=source, field=name)
        return float(quantity.to(modelica_to_pint(target_unit)).magnitude)
    except pint.DimensionalityError as exc:
        raise InputError(f"unit of {value!r} does not convert to {target_unit!r} ({exc})", source=source, field=name) from None
    except (pint.errors.UndefinedUnitError, ValueError, TypeError) as exc:
        raise InputError(f"cannot read {value!r} as a quantity ({exc})", source=source, field=name) from None
