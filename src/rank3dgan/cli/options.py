"""Option parsing shared by the subcommand groups."""

from __future__ import annotations

import json
from collections.abc import Sequence


def key_values(items: Sequence[str], flag: str) -> dict:
    """``["KEY=VALUE", ...]`` -> ``{KEY: value}``; values are JSON where they parse (3, 0.5,
    true, [64, 32]), else the string itself.

    Raises:
        ValueError: an item without ``=`` or a key (the message names ``flag``).
    """
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"{flag} {item!r} must look like KEY=VALUE")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out
