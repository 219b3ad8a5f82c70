"""Field-by-field validation helpers that name the offending field in their errors."""
from __future__ import annotations

import math
from typing import Any

from semantic_vtr.errors import SchemaError

__all__ = ['require', 'as_float', 'as_int', 'as_str', 'as_bool', 'as_vector', 'as_list', 'as_dict']


def require(data: Any, key: str, path: str, error: type[SchemaError] = SchemaError) -> Any:
    """``data[key]``, or an error naming ``path.key`` when missing."""
    if not isinstance(data, dict):
        raise error(f'{path or "document"}: expected an object, got {type(data).__name__}')
    if key not in data:
        raise error(f'{_join(path, key)}: missing required field')
    return data[key]


def _join(path: str, key: str) -> str:
    return f'{path}.{key}' if path else key


def as_dict(value: Any, path: str, error: type[SchemaError] = SchemaError) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise error(f'{path}: expected an object, got {type(value).__name__}')
    return value


def as_list(value: Any, path: str, error: type[SchemaError] = SchemaError) -> list[Any]:
    if not isinstance(value, list):
        raise error(f'{path}: expected a list, got {type(value).__name__}')
    return value


def as_float(value: Any, path: str, error: type[SchemaError] = SchemaError, *,
             finite: bool = True, min_value: float | None = None,
             max_value: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise error(f'{path}: expected a number, got {type(value).__name__}')
    out = float(value)
    if finite and not math.isfinite(out):
        raise error(f'{path}: must be finite, got {out}')
    if min_value is not None and out < min_value:
        raise error(f'{path}: must be >= {min_value}, got {out}')
    if max_value is not None and out > max_value:
        raise error(f'{path}: must be <= {max_value}, got {out}')
    return out


def as_int(value: Any, path: str, error: type[SchemaError] = SchemaError, *,
           min_value: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise error(f'{path}: expected an integer, got {type(value).__name__}')
    if min_value is not None and value < min_value:
        raise error(f'{path}: must be >= {min_value}, got {value}')
    return int(value)


def as_str(value: Any, path: str, error: type[SchemaError] = SchemaError, *,
           non_empty: bool = False) -> str:
    if not isinstance(value, str):
        raise error(f'{path}: expected a string, got {type(value).__name__}')
    if non_empty and not value:
        raise error(f'{path}: must not be empty')
    return value


def as_bool(value: Any, path: str, error: type[SchemaError] = SchemaError) -> bool:
    if not isinstance(value, bool):
        raise error(f'{path}: expected true/false, got {type(value).__name__}')
    return value


def as_vector(value: Any, length: int, path: str,
              error: type[SchemaError] = SchemaError) -> tuple[float, ...]:
    items = as_list(value, path, error)
    if len(items) != length:
        raise error(f'{path}: expected {length} numbers, got {len(items)}')
    return tuple(as_float(v, f'{path}[{i}]', error) for i, v in enumerate(items))
