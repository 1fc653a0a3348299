"""Lazy re-exports (plumbing): a package's names imported on first use, so that importing it costs nothing it
does not need (the root and ``envs`` import no physics until a world is asked for)."""

from __future__ import annotations

import importlib


def lazy_exports(package: str, names: dict[str, str], namespace: dict):
    """``(__getattr__, __dir__)`` for ``package`` whose attribute ``name`` is ``getattr(<package>.<names[name]>,
    name)``, imported on first access and then kept in ``namespace`` (the package's ``globals()``)."""

    def __getattr__(name: str):
        if name in names:
            value = getattr(importlib.import_module(f".{names[name]}", package), name)
            namespace[name] = value
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted([*namespace, *names])

    return __getattr__, __dir__
