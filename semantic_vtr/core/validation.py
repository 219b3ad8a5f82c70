"""Field-by-field validation helpers that name the offending field in their errors."""
from __future__ import annotations

import math
from typing import Any

from semantic_vtr.errors import SchemaError

__all__ = ['INT64_MAX', 'require', 'as_float', 'as_int', 'as_str', 'as_bool', 'as_vector',
           'as_list', 'as_dict']

INT64_MAX = 2 ** 63 - 1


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


def as_list(value: Any, path: str, error: type[SchemaError] = SchemaError, *,
            max_length: int | None = None) -> list[Any]:
    if not isinstance(value, list):
        raise error(f'{path}: expected a list, got {type(value).__name__}')
    if max_length is not None and len(value) > max_length:
        raise error(f'{path}: more than {max_length} items ({len(value)})')
    return value


def as_float(value: Any, path: str, error: type[SchemaError] = SchemaError, *,
             finite: bool = True, min_value: float | None = None,
             max_value: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise error(f'{path}: expected a number, got {type(value).__name__}')
    try:
        out = float(value)
    except OverflowError:  # an integer beyond any float
        raise error(f'{path}: out of range ({_size_of(value)})') from None
    if finite and not math.isfinite(out):
        raise error(f'{path}: must be finite, got {out}')
    if min_value is not None and out < min_value:
        raise error(f'{path}: must be >= {min_value}, got {out}')
    if max_value is not None and out > max_value:
        raise error(f'{path}: must be <= {max_value}, got {out}')
    return out


def as_int(value: Any, path: str, error: type[SchemaError] = SchemaError, *,
           min_value: int | None = None, max_value: int = INT64_MAX) -> int:
    """An integer within ``[min_value (default the int64 minimum), max_value]``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise error(f'{path}: expected an integer, got {type(value).__name__}')
    low = -INT64_MAX - 1 if min_value is None else min_value
    if not low <= value <= max_value:
        shown = value if abs(value) < 10 ** 30 else _size_of(value)
        raise error(f'{path}: must be in [{low}, {max_value}], got {shown}')
    return int(value)


def _size_of(value: int | float) -> str:
    return f'an integer of {len(str(abs(value)))} digits' if isinstance(value, int) \
        else repr(value)


def as_str(value: Any, path: str, error: type[SchemaError] = SchemaError, *,
           non_empty: bool = False, max_length: int = 4096) -> str:
    if not isinstance(value, str):
        raise error(f'{path}: expected a string, got {type(value).__name__}')
    if non_empty and not value:
        raise error(f'{path}: must not be empty')
    if len(value) > max_length:
        raise error(f'{path}: longer than {max_length} characters ({len(value)})')
    try:
        value.encode('utf-8')
    except UnicodeEncodeError as err:  # a lone surrogate from a JSON escape
        raise error(f'{path}: not valid Unicode text (character {err.start})') from None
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
