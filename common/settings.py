"""One place where a service's settings are built: defaults < config file < environment < command line.

Each service defines one pydantic model with a ``bus: BusSettings`` field and its own fields. The config
file is JSON or TOML with the same nesting. The environment holds the bus variables
(``ACTIVEVITAL_ROBOT_ID``, ``ACTIVEVITAL_CONNECT``, ...; see :func:`bus_settings_from_env`) and
``ACTIVEVITAL_<SERVICE>_<FIELD>`` for the service's top-level fields (values parsed as JSON when they
parse, else taken as strings).
"""

from __future__ import annotations

import json
import os
import tomllib
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from .errors import ConfigError

S = TypeVar("S", bound=BaseModel)

_BUS_ENV = {
    "ACTIVEVITAL_ROBOT_ID": ("robot_id", str),
    "ACTIVEVITAL_CONNECT": ("connect", list),
    "ACTIVEVITAL_LISTEN": ("listen", list),
    "ACTIVEVITAL_MODE": ("mode", str),
    "ACTIVEVITAL_ZENOH_CONFIG": ("zenoh_config", str),
}


def read_config_file(path: str | Path) -> dict[str, Any]:
    """Read a JSON or TOML settings file into a dict; ConfigError naming the file when it cannot."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: settings file not found")
    try:
        if p.suffix.lower() == ".toml":
            return tomllib.loads(p.read_text())
        data = json.loads(p.read_text())
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: cannot parse ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: expected an object at the top level")
    return data


def _merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def _env_layer(service: str, model: type[BaseModel], environ: dict[str, str]) -> dict[str, Any]:
    layer: dict[str, Any] = {}
    bus: dict[str, Any] = {}
    for var, (field, kind) in _BUS_ENV.items():
        if environ.get(var):
            value = environ[var]
            bus[field] = [e.strip() for e in value.split(",") if e.strip()] if kind is list else value
    if bus:
        layer["bus"] = bus
    prefix = f"ACTIVEVITAL_{service.upper().replace('-', '_')}_"
    for var, value in environ.items():
        if not var.startswith(prefix):
            continue
        field = var[len(prefix) :].lower()
        if field not in model.model_fields:
            raise ConfigError(f"environment variable {var}: {service} has no setting {field!r}")
        try:
            layer[field] = json.loads(value)
        except ValueError:
            layer[field] = value
    return layer


def build_settings(
    model: type[S],
    service: str,
    config_file: str | Path | None = None,
    cli: dict[str, Any] | None = None,
    environ: dict[str, str] | None = None,
) -> S:
    """Build ``model`` from defaults, ``config_file``, the environment and ``cli`` (later wins).

    ``cli`` holds only the options the user gave (``None`` values are ignored); nested settings use
    nested dicts, e.g. ``{"bus": {"robot_id": "r2"}}``.
    """
    data: dict[str, Any] = {}
    source = "defaults"
    if config_file is not None:
        data = read_config_file(config_file)
        source = str(config_file)
    data = _merge(data, _env_layer(service, model, dict(os.environ if environ is None else environ)))
    data = _merge(data, _drop_none(cli or {}))
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "(root)"
        raise ConfigError(
            f"{service} settings ({source}, environment, command line): {where}: {first['msg']}"
        ) from None


def _drop_none(values: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in values.items():
        if isinstance(v, dict):
            nested = _drop_none(v)
            if nested:
                out[k] = nested
        elif v is not None:
            out[k] = v
    return out
