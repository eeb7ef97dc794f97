"""Dotted-key access into nested mappings (bench.yaml, params.yaml, results)."""

from __future__ import annotations

from typing import Any, Mapping

__all__ = ["get_path", "MISSING"]

MISSING = object()


def get_path(tree: Mapping, dotted: str, default: Any = MISSING) -> Any:
    """The node at ``dotted`` (``motors.1.hover_pwm``; list items by index).

    Returns ``default`` when a part is missing; without a default raises ``KeyError`` naming the
    first missing part (``motors.5``).

    Parameters
    ----------
    tree : Mapping
        The nested mappings and lists to walk.
    dotted : str
        Dot-separated keys; a digit part indexes a list; ``""`` is ``tree`` itself.
    default : Any, optional
        Returned when a part is missing (omitted: raise ``KeyError``).
    """
    node: Any = tree
    parts = dotted.split(".") if dotted else []
    for i, part in enumerate(parts):
        if isinstance(node, Mapping) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            if default is MISSING:
                raise KeyError(".".join(parts[: i + 1]))
            return default
    return node
