"""Package names imported on first use (PEP 562), so command-line parsers load no torch."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


def lazy_names(package: str, table: dict[str, str], namespace: dict[str, Any]) -> tuple[Callable, Callable]:
    """``(__getattr__, __dir__)`` for ``package``: name -> module in ``table``, cached in ``namespace``."""

    def module_getattr(name: str) -> Any:
        if name not in table:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = namespace[name] = getattr(importlib.import_module(table[name]), name)
        return value

    def module_dir() -> list[str]:
        return sorted({*namespace, *table})

    return module_getattr, module_dir
