"""Typed dataclass <-> plain-YAML conversion: the one config mechanism (training, CUVO, pose network, SEA-RAFT).

A config is a tree of dataclasses whose fields are documented by the string literal right after each field
(the convention of `cuvo.data.sample.PairSample`); `field_docs` reads those docstrings back from the source.

- `from_dict(cls, data, where)` builds a dataclass from a plain mapping, checking every value against the
  field's type hint (bool, int, float, str, None, `X | None`, `Literal[...]`, `list[X]`, `tuple[X, ...]`,
  `tuple[X, Y]`, `dict[str, X]`, nested dataclasses). An unknown key or a wrong type raises `ConfigError`
  naming the dotted key (and the file, through `where`), with a close match suggested for typos.
- `checked_fields(obj)` applies the same checks to a dataclass built directly in code: a config's
  `__post_init__` calls it, so `CUVOConfig(variant="huge")` fails as a file with `variant: huge` does.
- A dataclass may define `implied(data) -> data` (a classmethod): it completes a plain mapping with what its
  other keys imply (e.g. the pose network's +C/+U switches from the CUVO variant) before `from_dict` checks it.
  Implied values are left out when saving, so the file states each fact once.
- `to_dict(obj)` is the inverse: only plain YAML types (dict, list, str, int, float, bool, None).
- `set_dotted(mapping, "a.b.c", value)` applies one `key=value` override to a plain mapping.
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import functools
import inspect
import textwrap
import types
import typing
from collections.abc import Mapping
from typing import Any, Literal, Union, get_args, get_origin

import yaml

from cuvo.errors import UserError


class ConfigError(UserError):
    """A config file or override does not fit the schema; the message names the key and, if known, the file."""


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _type_name(tp) -> str:
    origin = get_origin(tp)
    if tp is type(None):
        return "null"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin in (Union, types.UnionType):
        return " or ".join(_type_name(a) for a in get_args(tp))
    if origin in (list, tuple, dict):
        args = get_args(tp)
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            return f"list of {_type_name(args[0])}"
        if origin is tuple:
            return f"list of {len(args)} ({', '.join(_type_name(a) for a in args)})"
        if origin is dict:
            return f"mapping of {_type_name(args[1])}"
        return f"list of {_type_name(args[0])}" if args else "list"
    if dataclasses.is_dataclass(tp):
        return "mapping"
    plain = {float: "number", int: "integer", bool: "true/false", str: "string"}
    return plain.get(tp, getattr(tp, "__name__", str(tp)))


def _describe(value) -> str:
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({type(value).__name__})"


@functools.lru_cache(maxsize=None)
def _hints(cls) -> dict:
    return typing.get_type_hints(cls)


def _convert(tp, value, key: str):
    """Check/convert one plain value against a type hint; raise ConfigError naming `key`."""
    origin = get_origin(tp)
    if tp is Any:
        return value
    if tp is type(None):
        if value is None:
            return None
        raise ConfigError(f"{key}: expected null, got {_describe(value)}")
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        nested = [a for a in args if dataclasses.is_dataclass(a)]
        if isinstance(value, Mapping) and len(nested) == 1:  # a section: its own error names the key inside
            return _convert(nested[0], value, key)
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(arg, value, key)
            except ConfigError as exc:
                errors.append(exc)
        raise ConfigError(f"{key}: expected {_type_name(tp)}, got {_describe(value)}")
    if origin is Literal:
        choices = get_args(tp)
        if isinstance(value, bool) and ("on" if value else "off") in choices:
            value = "on" if value else "off"  # YAML 1.1 reads a bare on/off as a boolean
        if value in choices and not (isinstance(value, bool) and not any(isinstance(c, bool) for c in choices)):
            return value
        close = difflib.get_close_matches(str(value), [str(c) for c in choices], n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(f"{key}: expected one of {', '.join(repr(c) for c in choices)}, got {value!r}{hint}")
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{key}: expected a mapping of {tp.__name__} fields, got {_describe(value)}")
        return from_dict(tp, value, prefix=key)
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{key}: expected true or false, got {_describe(value)}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer() and abs(value) < 2**53:
            return int(value)  # 2.7e4 in YAML is a float; a whole one is accepted as the integer it names
        raise ConfigError(f"{key}: expected an integer, got {_describe(value)}")
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str):
            try:  # PyYAML reads `1e-4` (no dot) as a string; accept numeric strings for float fields
                return float(value)
            except ValueError:
                pass
        raise ConfigError(f"{key}: expected a number, got {_describe(value)}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{key}: expected a string, got {_describe(value)}")
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected {_type_name(tp)}, got {_describe(value)}")
        args = get_args(tp)
        if origin is list:
            inner = args[0] if args else Any
            return [_convert(inner, v, f"{key}[{i}]") for i, v in enumerate(value)]
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{key}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"{key}: expected {_type_name(tp)}, got {len(value)} values {list(value)!r}")
        return tuple(_convert(a, v, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{key}: expected {_type_name(tp)}, got {_describe(value)}")
        kt, vt = get_args(tp) or (str, Any)
        return {_convert(kt, k, f"{key} (key)"): _convert(vt, v, _join(key, str(k))) for k, v in value.items()}
    raise ConfigError(f"{key}: unsupported type {tp!r} in the schema")  # a bug in the schema, not the user


def from_dict(cls, data: Mapping, prefix: str = ""):
    """Build dataclass `cls` from a plain mapping; unknown keys and wrong types raise `ConfigError`."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{prefix or 'config'}: expected a mapping, got {_describe(data)}")
    implied = getattr(cls, "implied", None)
    if implied is not None:
        data = implied(dict(data))
    hints = _hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    unknown = [k for k in data if k not in names]
    if unknown:
        key = unknown[0]
        close = difflib.get_close_matches(str(key), names, n=1)
        hint = f" (did you mean '{_join(prefix, close[0])}'?)" if close else ""
        raise ConfigError(f"unknown key '{_join(prefix, str(key))}'{hint}; known keys here: {', '.join(names)}")
    kwargs = {name: _convert(hints[name], data[name], _join(prefix, name)) for name in names if name in data}
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (UserError, ValueError, TypeError) as exc:
        raise ConfigError(f"{prefix or 'config'}: {exc}") from None


def checked_fields(obj, prefix: str = "") -> dict[str, Any]:
    """{name: value} of the init fields of dataclass instance `obj`, each checked and converted against its type
    hint as `from_dict` does (lists become tuples, a mapping the nested dataclass); `ConfigError` names the
    field. Values already of their type come back equal, so calling it again is harmless."""
    hints = _hints(type(obj))
    return {f.name: _convert(hints[f.name], getattr(obj, f.name), _join(prefix, f.name))
            for f in dataclasses.fields(obj) if f.init}


def to_dict(obj) -> Any:
    """Dataclass tree -> plain YAML types (tuples become lists)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.init}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, Mapping):
        return {str(k): to_dict(v) for k, v in obj.items()}
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    raise TypeError(f"config value {obj!r} of type {type(obj).__name__} is not a plain YAML type")


def merge(base: Mapping, update: Mapping) -> dict:
    """Recursive dict merge: mappings merge key by key, anything else in `update` replaces `base`."""
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def set_dotted(mapping: dict, dotted: str, value) -> None:
    """`mapping["a"]["b"]["c"] = value` for `dotted = "a.b.c"`, creating intermediate mappings."""
    parts = dotted.split(".")
    if not all(parts):
        raise ConfigError(f"override key {dotted!r} is not a dotted name like trainer.batch_size")
    node = mapping
    for i, part in enumerate(parts[:-1]):
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        elif not isinstance(child, dict):
            raise ConfigError(f"override {dotted}: '{'.'.join(parts[:i + 1])}' is a value, not a section")
        node = child
    node[parts[-1]] = value


def resolve_dotted_key(cls, dotted: str) -> None:
    """Raise `ConfigError` unless `dotted` names a field of the dataclass tree `cls` (for overrides)."""
    node = cls
    done = []
    for part in dotted.split("."):
        if not dataclasses.is_dataclass(node):
            raise ConfigError(f"override {dotted}: '{'.'.join(done)}' is a value, not a section")
        names = [f.name for f in dataclasses.fields(node) if f.init]
        if part not in names:
            close = difflib.get_close_matches(part, names, n=1)
            hint = f" (did you mean '{'.'.join(done + [close[0]])}'?)" if close else ""
            raise ConfigError(f"unknown key '{'.'.join(done + [part])}' in override {dotted}{hint}")
        tp = _hints(node)[part]
        args = [a for a in get_args(tp) if a is not type(None)] if get_origin(tp) in (Union, types.UnionType) else []
        node = args[0] if len(args) == 1 and dataclasses.is_dataclass(args[0]) else tp
        done.append(part)


@functools.lru_cache(maxsize=None)
def field_docs(cls) -> dict[str, str]:
    """{field name: docstring} from the string literals that follow each field in the class source."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            source = textwrap.dedent(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        body = ast.parse(source).body[0].body
        for node, nxt in zip(body, body[1:]):
            if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(nxt, ast.Expr) \
                    and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
                docs[node.target.id] = inspect.cleandoc(nxt.value.value)
    return docs


def commented_yaml(obj, indent: int = 0) -> str:
    """The dataclass tree as YAML with each field's docstring as a comment above it (for `--print-config`)."""
    pad = " " * indent
    lines = []
    docs = field_docs(type(obj))
    for f in dataclasses.fields(obj):
        if not f.init:
            continue
        for line in docs.get(f.name, "").splitlines():
            lines.append(f"{pad}# {line}")
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            lines.append(f"{pad}{f.name}:")
            lines.append(commented_yaml(value, indent + 2))
        else:
            dumped = yaml.safe_dump({f.name: to_dict(value)}, default_flow_style=True, sort_keys=False, width=10**6)
            lines.append(pad + dumped.strip().removeprefix("{").removesuffix("}"))
    return "\n".join(lines)
