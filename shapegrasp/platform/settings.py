"""A service's settings: one pydantic model per service, loaded from a file, the environment
and the command line (later wins), and shown in its `info`.

    shapegrasp worker viewer --settings viewer.toml --set port=8081
    SHAPEGRASP_VIEWER_PORT=8081 shapegrasp worker viewer
    shapegrasp worker completion --set inference.steps=40

A file is JSON or TOML and holds the model's fields at its top level, a group of tuning
fields (a service's core configuration, such as completion's `inference`) as a table of its
own; `--set GROUP.FIELD=VALUE` sets one field of a group.
"""

from __future__ import annotations

import json
import os
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError

from shapegrasp.platform.errors import InvalidRequest


class ServiceSettings(BaseModel):
    """Base of every service's settings; a service without any has none of its own."""

    model_config = ConfigDict(extra="forbid", frozen=True)


S = TypeVar("S", bound=ServiceSettings)


def env_prefix(service: str) -> str:
    return f"SHAPEGRASP_{service.upper()}_"


def load_settings(
    model: type[S],
    service: str,
    file: Path | None = None,
    overrides: Sequence[str] = (),
    environ: Mapping[str, str] = os.environ,
) -> S:
    """`model` from `file`, then `SHAPEGRASP_<SERVICE>_<FIELD>` variables, then `FIELD=VALUE`
    overrides; InvalidRequest naming the source and field of anything wrong."""
    values: dict[str, object] = {}
    if file is not None:
        values |= _read(file)
    prefix = env_prefix(service)
    values |= {
        name: environ[prefix + name.upper()]
        for name in model.model_fields
        if prefix + name.upper() in environ
    }
    for item in overrides:
        name, equals, value = item.partition("=")
        if not equals:
            raise InvalidRequest(f"--set {item!r}: expected FIELD=VALUE")
        *groups, field = name.strip().split(".")
        group = values
        for part in groups:
            found = group.setdefault(part, {})
            if not isinstance(found, dict):
                raise InvalidRequest(f"--set {item!r}: {part} is a field, not a group")
            group = found
        group[field] = value
    try:
        return model.model_validate(values)
    except ValidationError as error:
        raise InvalidRequest.from_validation(error, f"{service} settings") from None


def _read(file: Path) -> dict[str, object]:
    if not file.is_file():
        raise InvalidRequest(f"settings file {str(file)!r} does not exist")
    try:
        if file.suffix.lower() == ".toml":
            return tomllib.loads(file.read_text())
        found = json.loads(file.read_text())
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as error:
        raise InvalidRequest(f"settings file {file.name!r} is not valid: {error}") from None
    if not isinstance(found, dict):
        raise InvalidRequest(f"settings file {file.name!r} must hold an object of fields")
    return found
