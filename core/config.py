"""Configuration files (YAML or JSON) loaded into plain dicts with clear errors.

``load_config(path)`` reads a YAML (``.yaml``/``.yml``, or anything not
``.json``) or JSON file whose top level is a mapping. ``merge_config`` lays a
loaded mapping over a dict of defaults and rejects what does not fit: unknown
keys (with the closest known key suggested), values of the wrong type, NaN or
infinite numbers, repeated keys. Every problem is a
:class:`~droneshield.core.formats.FormatIssue` (``file:line: key: message``,
the key a dotted path such as ``tracker.gate_probability``); all of them are
raised together in one :class:`ConfigError`.
"""
from __future__ import annotations

import difflib
import math
import os
from collections.abc import Mapping

import yaml

from .formats.common import FormatError, FormatIssue, open_text_in, show, text_of
from .formats.site import value_lines

__all__ = ["ConfigError", "load_config", "merge_config"]


class ConfigError(FormatError):
    """A configuration file that cannot be used; ``issues`` lists every problem."""

    what = "config"


class _Loader(yaml.SafeLoader):
    """Safe YAML that refuses repeated keys (PyYAML keeps the last one silently)."""


def _construct_mapping(loader, node, deep=False):
    seen = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"key {key!r} appears more than once (first on line {seen[key]})", key_node.start_mark
            )
        seen[key] = key_node.start_mark.line + 1
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def _yaml_lines(node, path="", out=None) -> dict:
    """Map dotted key paths of a composed YAML node tree to 1-based lines."""
    out = {} if out is None else out
    if node is None:
        return out
    out.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            sub = f"{path}.{k.value}" if path else str(k.value)
            out[sub] = k.start_mark.line + 1
            _yaml_lines(v, sub, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            _yaml_lines(v, f"{path}[{i}]", out)
    return out


def _line(lines: dict, key: str) -> int:
    while key:
        if key in lines:
            return lines[key]
        cut = max(key.rfind("."), key.rfind("["))
        key = key[:cut] if cut > 0 else ""
    return lines.get("", 1)


def _nonfinite(v, path, found):
    if isinstance(v, float) and not math.isfinite(v):
        found.append(path)
    elif isinstance(v, Mapping):
        for k, x in v.items():
            _nonfinite(x, f"{path}.{k}" if path else str(k), found)
    elif isinstance(v, list):
        for i, x in enumerate(v):
            _nonfinite(x, f"{path}[{i}]", found)


def load_config(path_or_file, defaults: Mapping | None = None) -> dict:
    """Load a YAML or JSON config file (path, ``"-"`` or text stream) into a dict.

    With ``defaults``, the result is :func:`merge_config` ``(defaults, loaded)``.
    Raises :class:`ConfigError` naming file, line and key for every problem.
    """
    with open_text_in(path_or_file) as (stream, source):
        try:
            text = text_of(stream, source)
        except FormatError as exc:  # a byte that is not UTF-8
            raise ConfigError(exc.issues, source) from None
    is_json = isinstance(path_or_file, (str, os.PathLike)) and str(path_or_file).lower().endswith(".json")
    lines: dict = {}
    if is_json:
        from .formats.common import duplicate_key_issues, loads

        try:
            data = loads(text)
        except ValueError as exc:
            raise ConfigError([FormatIssue(source, getattr(exc, "lineno", 1), "json", f"malformed JSON: {exc}")], source) from None
        lines = value_lines(text)
        dup = duplicate_key_issues(data, source, 1)
        if dup:
            raise ConfigError([FormatIssue(i.file, _line(lines, i.field), i.field, i.message, i.value) for i in dup], source)
    else:
        try:
            lines = _yaml_lines(yaml.compose(text, Loader=_Loader))
            data = yaml.load(text, Loader=_Loader)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            line = mark.line + 1 if mark is not None else 1
            problem = getattr(exc, "problem", None) or str(exc)
            raise ConfigError([FormatIssue(source, line, "yaml", f"invalid YAML: {problem}")], source) from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError([FormatIssue(source, 1, "config", f"expected a mapping of keys to values at the top level, got {type(data).__name__}")], source)
    bad = []
    _nonfinite(data, "", bad)
    if bad:
        raise ConfigError([FormatIssue(source, _line(lines, p), p, "expected a finite number, got NaN or infinity") for p in bad], source)
    if defaults is not None:
        return merge_config(defaults, data, source, lines)
    return data


def _kind(v) -> str:
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, int):
        return "an integer"
    if isinstance(v, float):
        return "a number"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list):
        return "a list"
    if isinstance(v, Mapping):
        return "a mapping"
    return "null" if v is None else type(v).__name__


def _fits(default, value) -> bool:
    if default is None:
        return True
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, float):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(default, (list, tuple)):
        return isinstance(value, list)
    return isinstance(value, type(default))


def merge_config(defaults: Mapping, overrides: Mapping, source: str = "<config>", lines: dict | None = None) -> dict:
    """``defaults`` updated (recursively) with ``overrides``; every key must exist in ``defaults``.

    A default of ``None`` accepts any value; a float default accepts integers
    (stored as floats); nested mappings merge key by key. Raises
    :class:`ConfigError` listing every unknown key and wrongly typed value.
    """
    lines = lines or {}
    issues: list = []
    merged = _merge(defaults, overrides, "", source, lines, issues)
    if issues:
        raise ConfigError(issues, source)
    return merged


def _merge(defaults, overrides, prefix, source, lines, issues) -> dict:
    out = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in defaults.items()}
    for key, value in overrides.items():
        path = f"{prefix}{key}"
        if key not in defaults:
            near = difflib.get_close_matches(str(key), [str(k) for k in defaults], n=1)
            hint = f"; did you mean {near[0]!r}?" if near else f" (known: {', '.join(map(str, defaults))})"
            issues.append(FormatIssue(source, _line(lines, path), path, f"unknown key{hint}", key))
            continue
        default = defaults[key]
        if isinstance(default, Mapping):
            if not isinstance(value, Mapping):
                issues.append(FormatIssue(source, _line(lines, path), path, f"expected a mapping, got {_kind(value)} {show(value)}", value))
                continue
            out[key] = _merge(default, value, path + ".", source, lines, issues)
        elif not _fits(default, value):
            issues.append(FormatIssue(source, _line(lines, path), path, f"expected {_kind(default)}, got {_kind(value)} {show(value)}", value))
        else:
            out[key] = float(value) if isinstance(default, float) else value
    return out
