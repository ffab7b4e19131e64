"""The allowed values of a config dataclass's ``Literal`` fields, checked on construction.

The TOML loader checks them for files (``_load``); this does the same for configs made in
Python, where a misspelt choice (``ProcessingConfig(body_frame="trunk")``) used to fall
through to some default branch without a word.
"""

from __future__ import annotations

import typing
from typing import Literal

__all__ = ["check_choices"]


_CHOICES: dict[type, dict[str, tuple[object, ...]]] = {}


def _choices(cls: type) -> dict[str, tuple[object, ...]]:
    if cls in _CHOICES:
        return _CHOICES[cls]
    hints = typing.get_type_hints(cls)
    _CHOICES[cls] = {
        name: typing.get_args(hint)
        for name, hint in hints.items()
        if typing.get_origin(hint) is Literal
    }
    return _CHOICES[cls]


def check_choices(config: object) -> None:
    """Raise ``ValueError`` naming the field when a ``Literal`` field holds another value."""
    for name, choices in _choices(type(config)).items():
        value = getattr(config, name)
        if value not in choices:
            raise ValueError(f"{name}: expected one of {list(choices)}, got {value!r}")
