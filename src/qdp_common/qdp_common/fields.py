"""Field metadata of config dataclasses: a range declared once, checked in __post_init__ and by ROS.

`bounded(default, low, high)` makes a dataclass field whose allowed range lives in its metadata;
`check_bounds(self)` (call it from `__post_init__`) raises ValueError naming the field, the value and the
range; `qdp_common.ros.params` declares the same range on the node's parameter. `field_docs(cls)` reads the
docstrings written under each field (the house style), for parameter descriptions.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
import textwrap
from functools import cache
from typing import Any

RANGE_KEY = "qdp_range"


def bounded(default: float | int, low: float | int, high: float | int) -> Any:
    """A dataclass field with `default` whose value (or every item of a tuple value) must lie in [low, high]."""
    return dataclasses.field(default=default, metadata={RANGE_KEY: (low, high)})


def field_range(field: dataclasses.Field[Any]) -> tuple[float | int, float | int] | None:
    """The (low, high) range of a field made with `bounded`, else None."""
    return field.metadata.get(RANGE_KEY)


def check_bounds(obj: Any, prefix: str = "") -> None:
    """Raise ValueError for the first field of dataclass `obj` outside its `bounded` range."""
    for f in dataclasses.fields(obj):
        bounds = field_range(f)
        if bounds is None:
            continue
        value = getattr(obj, f.name)
        items = value if isinstance(value, tuple) else (value,)
        low, high = bounds
        for item in items:
            if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item) \
                    or not low <= item <= high:
                raise ValueError(f"{prefix}{f.name} = {value!r} must be within [{low}, {high}]")


@cache
def field_docs(cls: type) -> dict[str, str]:
    """{field name: the docstring written under it} for a dataclass defined in a source file."""
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    tree = ast.parse(source)
    docs: dict[str, str] = {}
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    for stmt, nxt in zip(body, body[1:]):
        if isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name) and isinstance(nxt, ast.Expr) \
                and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
            docs[stmt.target.id] = " ".join(nxt.value.value.split())
    return docs
