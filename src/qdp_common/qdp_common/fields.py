"""Field metadata of config dataclasses: a range declared once, checked in __post_init__ and by ROS.

`bounded(default, low, high)` makes a dataclass field whose allowed range lives in its metadata;
`check_bounds(self)` (call it from `__post_init__`) raises ValueError naming the field, the value and the
range; `qdp_common.ros.params` declares the same range on the node's parameter. A condition that is not a range
(one field against another, a list that must increase) is checked by `__post_init__` and stated once in words in
the field's metadata (`bounded(..., rule=...)` or `ruled(default, rule)`), which the parameter's descriptor
carries as its additional constraints. `field_docs(cls)` reads the docstrings written under each field (the house
style), for parameter descriptions.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
import numbers
import textwrap
from functools import cache
from typing import Any

RANGE_KEY = "qdp_range"
RULE_KEY = "qdp_rule"


def bounded(default: Any, low: float | int, high: float | int, rule: str = "") -> Any:
    """A dataclass field with `default` whose value (or every item of a tuple value) must lie in [low, high];
    `rule`: a further condition that `__post_init__` checks, in words."""
    metadata: dict[str, Any] = {RANGE_KEY: (low, high)}
    if rule:
        metadata[RULE_KEY] = rule
    return dataclasses.field(default=default, metadata=metadata)


def ruled(default: Any, rule: str) -> Any:
    """A dataclass field with `default` whose allowed values `__post_init__` checks by `rule` (in words)."""
    return dataclasses.field(default=default, metadata={RULE_KEY: rule})


def field_range(field: dataclasses.Field[Any]) -> tuple[float | int, float | int] | None:
    """The (low, high) range of a field made with `bounded`, else None."""
    return field.metadata.get(RANGE_KEY)


def field_rule(field: dataclasses.Field[Any]) -> str:
    """The rule in words of a field made with `bounded(..., rule=...)` or `ruled`, else ""."""
    return field.metadata.get(RULE_KEY, "")


def check_bounds(obj: Any, prefix: str = "") -> None:
    """Raise ValueError for the first field of dataclass `obj` outside its `bounded` range (None: unset, allowed)."""
    for f in dataclasses.fields(obj):
        bounds = field_range(f)
        if bounds is None:
            continue
        value = getattr(obj, f.name)
        if value is None:  # an optional field left unset
            continue
        items = value if isinstance(value, tuple) else (value,)
        low, high = bounds
        for item in items:
            if isinstance(item, bool) or not isinstance(item, numbers.Real) or not math.isfinite(item) \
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
