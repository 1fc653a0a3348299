"""Validation of configs: each field declares what it allows, each section checks its own rules.

:func:`setting` is a dataclass ``field`` carrying the field's constraints (a range, choices, a pattern, whether
``None`` is allowed and what it means); :func:`check_fields` walks a config's dataclasses, checks every field
against its constraints, then calls the section's ``check(prefix)`` for rules across its fields. Every error is
a :class:`ConfigError` that names the key, the bad value and what is allowed, raised before any work is done.
"""

from __future__ import annotations

import math
import re
from dataclasses import MISSING, field, fields, is_dataclass


class ConfigError(ValueError):
    """A config value that is not allowed (the message names the key, the value and what is allowed)."""


def setting(default, *, gt=None, ge=None, lt=None, le=None, choices=None, pattern: str | None = None,
            optional: str | None = None):
    """A dataclass field with constraints.

    Args:
        gt, ge, lt, le: bounds of a number.
        choices: the allowed values, or a callable returning them (a registry that grows at run time).
        pattern: a regular expression the whole string must match.
        optional: when ``None`` is allowed, what it means (e.g. ``"no clipping"``).
    """
    rules = {"gt": gt, "ge": ge, "lt": lt, "le": le, "choices": choices, "pattern": pattern, "optional": optional}
    return field(default=default, metadata={"rules": rules})


def _allowed(rules: dict) -> str:
    choices = rules["choices"]
    if choices is not None:
        choices = choices() if callable(choices) else choices
        text = f"one of {sorted(choices)}"
    elif rules["pattern"] is not None:
        text = f"a string matching {rules['pattern']!r}"
    else:
        parts = [f"{op} {rules[key]}" for key, op in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<="))
                 if rules[key] is not None]
        text = "a finite number " + " and ".join(parts) if parts else "a value"
    if rules["optional"]:
        text += f", or null ({rules['optional']})"
    return text


def _violates(value, rules: dict) -> bool:
    if value is None:
        return not rules["optional"]
    choices = rules["choices"]
    if choices is not None:
        return value not in (choices() if callable(choices) else choices)
    if rules["pattern"] is not None:
        return not (isinstance(value, str) and re.fullmatch(rules["pattern"], value))
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return any(rules[k] is not None for k in ("gt", "ge", "lt", "le"))
    if isinstance(value, float) and not math.isfinite(value):
        return True
    return ((rules["gt"] is not None and not value > rules["gt"]) or (rules["ge"] is not None and not value >= rules["ge"])
            or (rules["lt"] is not None and not value < rules["lt"]) or (rules["le"] is not None and not value <= rules["le"]))


def check_fields(section, prefix: str = "") -> None:
    """Check every field of the dataclass ``section`` (recursively), then its ``check(prefix)`` rule, if any."""
    for f in fields(section):
        value = getattr(section, f.name)
        key = f"{prefix}{f.name}"
        if is_dataclass(value):
            check_fields(value, f"{key}.")
            continue
        rules = f.metadata.get("rules")
        if rules is not None and _violates(value, rules):
            raise ConfigError(f"{key}={value!r} is not allowed; allowed: {_allowed(rules)}")
    check = getattr(section, "check", None)
    if callable(check):
        check(prefix)


def flatten(mapping: dict, prefix: str = "") -> dict:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}``: a config as dotted keys (for comparing, logging and naming runs)."""
    out = {}
    for key, value in mapping.items():
        out.update(flatten(value, f"{prefix}{key}.") if isinstance(value, dict) else {f"{prefix}{key}": value})
    return out


def _object_type(node):
    """The dataclass a typed DictConfig node holds (e.g. the chosen strategy's config), or None."""
    from omegaconf import DictConfig, OmegaConf

    kind = OmegaConf.get_type(node) if isinstance(node, DictConfig) else None
    return kind if kind is not None and is_dataclass(kind) else None


def unknown_keys(node, schema, prefix: str = "") -> list[str]:
    """Keys of the mapping ``node`` (a DictConfig or dict) that the dataclass ``schema`` does not have."""
    known = {f.name: f for f in fields(schema)}
    bad = []
    for key in node.keys():
        if key not in known:
            bad.append(f"{prefix}{key}")
            continue
        sub = known[key]
        child = node[key]
        sub_type = _object_type(child) or (sub.default_factory if sub.default_factory is not MISSING else None)
        if sub_type is not None and is_dataclass(sub_type) and hasattr(child, "keys"):
            bad += unknown_keys(child, sub_type, f"{prefix}{key}.")
    return bad


__all__ = ["ConfigError", "check_fields", "flatten", "setting", "unknown_keys"]
