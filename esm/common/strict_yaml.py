"""Strict YAML loading shared by every data file of the project.

One loader for vehicles, surfaces, tracks and planner/OCP settings: it reads a
mapping, rejects unknown and missing keys, checks types and ranges, and names
the file and the field in every error (:class:`esm.common.errors.ConfigError`).
"""
from __future__ import annotations

import dataclasses
import math

from pathlib import Path
from typing import Any, Mapping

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


def read_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """Read a YAML file whose top level is a mapping.

    Raises:
        ConfigError: file missing, unreadable, not YAML, or not a mapping.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read file ({exc.strerror})") from None
    try:
        data = yaml.safe_load(text)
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


