"""JSON Schema files of every message, for apps written in other languages."""

from __future__ import annotations

import json
from pathlib import Path

from . import MESSAGES


def export_json_schemas(directory: Path) -> list[Path]:
    """Write `<Message>.schema.json` for every message; returns the files written."""
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for model in MESSAGES:
        schema = model.model_json_schema(mode="validation")
        schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
        path = directory / f"{model.__name__}.schema.json"
        path.write_text(json.dumps(schema, indent=2, sort_keys=True) + "\n")
        written.append(path)
    return written
