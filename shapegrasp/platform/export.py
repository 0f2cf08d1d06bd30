"""JSON Schema files of every message, and the operations table, for apps in other languages."""

from __future__ import annotations

import json
from pathlib import Path

from shapegrasp.platform import keys
from shapegrasp.schemas import MESSAGES


def export_json_schemas(directory: Path) -> list[Path]:
    """Write `<Message>.schema.json` for every message and `operations.json` (every key with
    the names of its messages and its roles, from `shapegrasp.platform.keys`); returns the files."""
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for model in MESSAGES:
        schema = model.model_json_schema(mode="validation")
        schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
        path = directory / f"{model.__name__}.schema.json"
        path.write_text(json.dumps(schema, indent=2, sort_keys=True) + "\n")
        written.append(path)
    table = {
        "operations": [
            {
                "key": op.key,
                "request": op.request.__name__,
                "reply": op.reply.__name__,
                "servers": list(op.servers),
                "callers": list(op.callers),
                "timeout_s": op.timeout_s,
                "summary": op.summary,
            }
            for op in keys.OPERATIONS
        ],
        "topics": [
            {
                "key": topic.key,
                "message": topic.message.__name__,
                "publisher": topic.publisher,
                "subscribers": list(topic.subscribers),
                "summary": topic.summary,
            }
            for topic in keys.TOPICS
        ],
    }
    path = directory / "operations.json"
    path.write_text(json.dumps(table, indent=2) + "\n")
    return [*written, path]
