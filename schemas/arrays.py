"""Typed numeric arrays for messages: numpy inside, `{dtype, shape, data}` on the wire.

A field declared as ``Annotated[np.ndarray, ArraySpec(("float32", "float64"), (None, 3))]``
accepts a numpy array (or nested lists) in Python and the encoded object in JSON, checks
dtype, shape, size and finiteness, and names the problem when one of them is wrong. The wire
form is little-endian, C-ordered, base64-encoded bytes::

    {"dtype": "float32", "shape": [1024, 3], "data": "AACAPwAAAEA..."}
"""

from __future__ import annotations

import base64
import binascii
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import GetCoreSchemaHandler, GetJsonSchemaHandler
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import core_schema

WIRE_DTYPES = ("bool", "uint8", "uint16", "int32", "int64", "float32", "float64")
DEFAULT_MAX_ELEMENTS = 16_000_000


def encode_array(array: np.ndarray) -> dict[str, Any]:
    """The wire form of an array."""
    little = array.astype(array.dtype.newbyteorder("<"), copy=False)
    return {
        "dtype": array.dtype.name,
        "shape": list(array.shape),
        "data": base64.b64encode(np.ascontiguousarray(little).tobytes()).decode("ascii"),
    }


def decode_array(encoded: dict[str, Any], max_elements: int = DEFAULT_MAX_ELEMENTS) -> np.ndarray:
    """An array from its wire form; raises ValueError naming what is malformed."""
    missing = {"dtype", "shape", "data"} - set(encoded)
    if missing:
        raise ValueError(f"encoded array lacks {sorted(missing)}; expected {{dtype, shape, data}}")
    dtype_name, shape, data = encoded["dtype"], encoded["shape"], encoded["data"]
    if dtype_name not in WIRE_DTYPES:
        raise ValueError(f"dtype {dtype_name!r} is not one of {list(WIRE_DTYPES)}")
    if not isinstance(shape, list) or not all(
        isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape
    ):
        raise ValueError(f"shape must be a list of non-negative integers, got {shape!r}")
    count = int(np.prod(shape, dtype=np.int64)) if shape else 1
    if count > max_elements:
        raise ValueError(f"array of {count} elements exceeds the limit of {max_elements}")
    if not isinstance(data, str):
        raise ValueError("data must be a base64 string")
    try:
        raw = base64.b64decode(data, validate=True)
    except (binascii.Error, ValueError) as exc:
        raise ValueError(f"data is not valid base64: {exc}") from None
    dtype = np.dtype(dtype_name).newbyteorder("<")
    if len(raw) != count * dtype.itemsize:
        raise ValueError(
            f"data holds {len(raw)} bytes but shape {shape} of {dtype_name} needs "
            f"{count * dtype.itemsize}"
        )
    return np.frombuffer(raw, dtype=dtype).reshape(shape).astype(dtype_name, copy=True)


@dataclass(frozen=True)
class ArraySpec:
    """Constraints of one array field: allowed dtypes, shape (None = any length), limits."""

    dtypes: Sequence[str]
    shape: Sequence[int | None]
    max_elements: int = DEFAULT_MAX_ELEMENTS
    allow_nan: bool = False

    def check(self, value: Any) -> np.ndarray:
        if isinstance(value, dict):
            array = decode_array(value, self.max_elements)
        elif isinstance(value, np.ndarray):
            array = value
        elif isinstance(value, list | tuple):
            array = np.asarray(value)
            if array.dtype.kind in "fi" and array.dtype.name not in self.dtypes:
                array = array.astype(self.dtypes[0])
        else:
            raise ValueError(f"expected an array, got {type(value).__name__}")
        if array.dtype.name not in self.dtypes:
            raise ValueError(f"dtype {array.dtype.name} is not one of {list(self.dtypes)}")
        if array.ndim != len(self.shape) or any(
            want is not None and have != want
            for have, want in zip(array.shape, self.shape, strict=False)
        ):
            wanted = tuple("N" if n is None else n for n in self.shape)
            raise ValueError(f"shape {tuple(array.shape)} does not match {wanted}")
        if array.size > self.max_elements:
            raise ValueError(
                f"array of {array.size} elements exceeds the limit of {self.max_elements}"
            )
        if array.dtype.kind == "f":
            bad = ~np.isfinite(array) if not self.allow_nan else np.isinf(array)
            if bad.any():
                what = "inf" if self.allow_nan else "NaN or inf"
                raise ValueError(f"{int(bad.sum())} {what} values; every value must be finite")
        return array

    def __get_pydantic_core_schema__(
        self, source: Any, handler: GetCoreSchemaHandler
    ) -> core_schema.CoreSchema:
        return core_schema.no_info_plain_validator_function(
            self.check,
            serialization=core_schema.plain_serializer_function_ser_schema(
                encode_array, when_used="json"
            ),
        )

    def __get_pydantic_json_schema__(
        self, schema: core_schema.CoreSchema, handler: GetJsonSchemaHandler
    ) -> JsonSchemaValue:
        shape = ["N" if n is None else n for n in self.shape]
        return {
            "type": "object",
            "description": f"numeric array, dtype in {list(self.dtypes)}, shape {shape}, "
            "little-endian C-order bytes in base64",
            "properties": {
                "dtype": {"type": "string", "enum": list(self.dtypes)},
                "shape": {
                    "type": "array",
                    "items": {"type": "integer", "minimum": 0},
                    "minItems": len(self.shape),
                    "maxItems": len(self.shape),
                },
                "data": {"type": "string", "contentEncoding": "base64"},
            },
            "required": ["dtype", "shape", "data"],
        }
