"""Strict YAML loading shared by every data file of the project.

One loader for vehicles, surfaces, tracks and planner/OCP settings: it reads a
mapping, rejects unknown and missing keys, checks types and ranges, and names
the file and the field in every error (:class:`esm.common.errors.ConfigError`).
:func:`load_layered` reads a file that names a ``base:`` and gives only what
differs from it (the plant files of :mod:`planner.plant`).
"""
from __future__ import annotations

import dataclasses
import math

from pathlib import Path
from typing import Any, Callable, Mapping

import yaml

from esm.common.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class Field:
    """Schema of one key of a YAML mapping.

    Attributes:
        kind: Python type the value must have (``float`` accepts ints too).
        unit: physical unit, stated in error messages ("" if dimensionless).
        low, high: inclusive bounds for numbers (``None`` = unbounded).
        positive: number must be strictly greater than zero.
        choices: allowed values for strings.
        required: key must be present (else ``default`` is used).
        default: value used when the key is absent and not required.
    """

    kind: type
    unit: str = ""
    low: float | None = None
    high: float | None = None
    positive: bool = False
    choices: tuple[str, ...] | None = None
    required: bool = True
    default: Any = None


class _DuplicateKey(Exception):
    """A mapping of a YAML file gives one key twice (``key``, the 1-based
    ``first`` and ``again`` lines)."""

    def __init__(self, key: Any, first: int, again: int):
        super().__init__(key, first, again)
        self.key, self.first, self.again = key, first, again


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, except that a mapping giving a key twice is an
    error (PyYAML keeps the last value silently, so a pasted line could
    override a setting unseen)."""


def _unique_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    """Construct a mapping node, raising :class:`_DuplicateKey` on a repeated key."""
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            first = seen.get(key)
        except TypeError:                      # an unhashable key: the constructor below reports it
            continue
        if first is not None:
            raise _DuplicateKey(key, first, key_node.start_mark.line + 1)
        seen[key] = key_node.start_mark.line + 1
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _unique_mapping)


def read_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """Read a YAML file whose top level is a mapping.

    Raises:
        ConfigError: file missing, unreadable, not YAML, a mapping that gives
            a key twice, or not a mapping.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read file ({exc.strerror})") from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except _DuplicateKey as dup:
        raise ConfigError(f"{path}: key {dup.key!r} is given twice (lines {dup.first} and {dup.again}); "
                          "keep one") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}: not valid YAML{where}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping of key: value")
    return data


def check_value(where: str, key: str, value: Any, field: Field) -> Any:
    """Check one value against its :class:`Field`; return it converted.

    ``where`` names the file (and section) for the error message.
    """
    unit = f" [{field.unit}]" if field.unit else ""
    if field.kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: field '{key}'{unit} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{where}: field '{key}'{unit} must be finite, got {value!r}")
    elif field.kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: field '{key}'{unit} must be a whole number, got {value!r}")
    elif field.kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: field '{key}' must be true or false, got {value!r}")
    elif field.kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: field '{key}' must be a string, got {value!r}")
        if field.choices is not None and value not in field.choices:
            raise ConfigError(
                f"{where}: field '{key}' is {value!r}; allowed values: {', '.join(field.choices)}")
    elif not isinstance(value, field.kind):
        raise ConfigError(f"{where}: field '{key}' must be a {field.kind.__name__}, got {value!r}")
    if field.kind in (float, int):
        if field.positive and not value > 0:
            raise ConfigError(f"{where}: field '{key}'{unit} must be > 0, got {value}")
        if field.low is not None and value < field.low:
            raise ConfigError(f"{where}: field '{key}'{unit} must be >= {field.low}, got {value}")
        if field.high is not None and value > field.high:
            raise ConfigError(f"{where}: field '{key}'{unit} must be <= {field.high}, got {value}")
    return value


def check_mapping(where: str, data: Mapping[str, Any], schema: Mapping[str, Field]) -> dict[str, Any]:
    """Validate ``data`` against ``schema``: no unknown keys, no missing
    required keys, every value of the right type and range.

    Returns a new dict holding every schema key (defaults filled in).
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping of key: value, got {data!r}")
    unknown = sorted(set(data) - set(schema))
    if unknown:
        raise ConfigError(
            f"{where}: unknown field(s) {', '.join(map(str, unknown))}; "
            f"allowed fields: {', '.join(schema)}")
    out: dict[str, Any] = {}
    for key, field in schema.items():
        if key not in data:
            if field.required:
                unit = f" [{field.unit}]" if field.unit else ""
                raise ConfigError(f"{where}: missing field '{key}'{unit}")
            out[key] = field.default
            continue
        out[key] = check_value(where, key, data[key], field)
    return out


def schema_of(cls: type) -> dict[str, Field]:
    """Build a schema from a dataclass whose fields carry
    ``metadata={"field": Field(...)}``."""
    return {f.name: f.metadata["field"] for f in dataclasses.fields(cls) if "field" in f.metadata}


def field(kind: type, unit: str = "", *, doc: str = "", **kw: Any) -> Any:
    """Dataclass field declaration carrying its YAML :class:`Field` schema."""
    spec = Field(kind, unit, **kw)
    if spec.required:
        return dataclasses.field(metadata={"field": spec, "doc": doc})
    return dataclasses.field(default=spec.default, metadata={"field": spec, "doc": doc})


def load_dataclass(cls: type, path: str | Path, data: Mapping[str, Any] | None = None):
    """Load ``cls`` (a dataclass declared with :func:`field`) from a YAML file,
    strictly. ``data`` may be given to validate an already-parsed mapping."""
    if data is None:
        data = read_yaml_mapping(path)
    values = check_mapping(str(path), data, schema_of(cls))
    obj = cls(**values)
    validate = getattr(obj, "validate", None)
    if validate is not None:
        validate(str(path))
    return obj


def resolve_named_file(name_or_path: str | Path, folder: Path, kind: str) -> Path:
    """Turn a shipped name (``reference_car``) or a path into a file path.

    Raises:
        ConfigError: neither a shipped name nor an existing file; the message
            lists the shipped names.
    """
    text = str(name_or_path)
    candidate = Path(text)
    if candidate.suffix in (".yaml", ".yml") or "/" in text or candidate.exists():
        if not candidate.is_file():
            raise ConfigError(f"{candidate}: {kind} file not found")
        return candidate
    shipped = sorted(p.stem for p in folder.glob("*.yaml"))
    path = folder / f"{text}.yaml"
    if not path.is_file():
        raise ConfigError(
            f"unknown {kind} '{text}'; shipped {kind}s: {', '.join(shipped)} (or give a path to a .yaml file)")
    return path


def resolve_base(path: Path, base: Any, shipped_dir: Path, kind: str, base_key: str = "base") -> Path:
    """The file a ``base:`` entry of the file ``path`` names: a shipped name
    (a ``.yaml`` file of ``shipped_dir``) or a path relative to ``path``'s folder.

    Raises:
        ConfigError: the entry is not a non-empty string, or names no file;
            the message names ``path`` and lists the shipped names.
    """
    if not isinstance(base, str) or not base.strip():
        raise ConfigError(f"{path}: '{base_key}' must be a shipped {kind} name or a path to a .yaml file, "
                          f"got {base!r}")
    if Path(base).suffix in (".yaml", ".yml") or "/" in base or "\\" in base:
        target = Path(base) if Path(base).is_absolute() else path.parent / base
        if not target.is_file():
            raise ConfigError(f"{path}: {base_key} '{base}' not found ({target} is not a file)")
        return target
    target = shipped_dir / f"{base}.yaml"
    if not target.is_file():
        shipped = ", ".join(sorted(p.stem for p in shipped_dir.glob("*.yaml")))
        raise ConfigError(f"{path}: {base_key} '{base}' is not a shipped {kind} (shipped: {shipped}; "
                          "or give a path to a .yaml file relative to this file)")
    return target


def merge_layers(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base``, key by key; nested mappings are merged
    the same way (a variant may change one entry of a nested mapping)."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge_layers(out[key], value)
        else:
            out[key] = value
    return out


def load_layered(path: str | Path, *, shipped_dir: Path, kind: str,
                 check: Callable[[Path, dict[str, Any], bool], dict[str, Any]],
                 base_key: str = "base") -> dict[str, Any]:
    """Checked values of a data file that may name a ``base:`` file and give
    only what differs from it, over the values of its base chain.

    Each file of the chain is checked on its own by ``check(path, data,
    complete)`` (``data`` without the base key; ``complete`` is True for the
    file at the root of the chain, which must give every required key), so
    an error names the file that holds the bad key. The checked values are
    then merged with :func:`merge_layers`, the variant's over its base's.

    Raises:
        ConfigError: what ``check`` raises, an unreadable file, a missing
            base, or a base cycle (the message lists the chain).
    """
    return _load_layer(Path(path), shipped_dir, kind, check, base_key, ())


def _load_layer(path: Path, shipped_dir: Path, kind: str, check, base_key: str,
                chain: tuple[Path, ...]) -> dict[str, Any]:
    here = path.resolve()
    if here in chain:
        loop = " -> ".join(str(p) for p in chain + (here,))
        raise ConfigError(f"{path}: {base_key} cycle: {loop}")
    data = dict(read_yaml_mapping(path))
    has_base = base_key in data
    base = data.pop(base_key, None)
    own = check(path, data, not has_base)
    if not has_base:
        return own
    below = _load_layer(resolve_base(path, base, shipped_dir, kind, base_key), shipped_dir, kind, check,
                        base_key, chain + (here,))
    return merge_layers(below, own)


def check_partial(where: str, data: Any, schema: Mapping[str, Field]) -> dict[str, Any]:
    """Like :func:`check_mapping` for a variant file's own keys: unknown keys
    and bad values are errors, absent keys are left out (they come from the base)."""
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping of key: value, got {data!r}")
    unknown = sorted(map(str, set(data) - set(schema)))
    if unknown:
        raise ConfigError(f"{where}: unknown field(s) {', '.join(unknown)}; allowed fields: {', '.join(schema)}")
    return {k: check_value(where, k, v, schema[k]) for k, v in data.items()}
