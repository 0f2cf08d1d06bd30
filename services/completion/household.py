"""The household meshes of `data/household/`: real shapes, split into train and test.

The split is a rule, fixed before any result was seen: objects are grouped into families (the
name without its colour or size word and its trailing number, so `blue_cup` and `yellow_cup`,
or `book_1` and `book_2`, are one family) and a family is a test family when the CRC-32 of its
name is divisible by 3. Whole families go to one side, so no near-copy of a test object is
trained on. Non-watertight meshes (6 of 80) are left out of both: their signed distance and
their Jaccard similarity are undefined.
"""

from __future__ import annotations

import json
import re
import zlib
from pathlib import Path
from typing import Literal

import trimesh

HOUSEHOLD = Path(__file__).resolve().parents[2] / "data" / "household"
"""The set as the repository carries it, with its licence (`data/household/LICENSE`)."""
QUALIFIERS = {
    "black",
    "blue",
    "green",
    "grey",
    "orange",
    "red",
    "yellow",
    "clear",
    "small",
    "medium",
    "large",
    "extra",
    "mini",
}
TEST_MODULUS = 3


def family(name: str) -> str:
    """`yellow_cup` → `cup`, `book_holder_2` → `book_holder`, `extra_large_clamp` → `clamp`."""
    words = re.sub(r"_\d+$", "", name).split("_")
    while len(words) > 1 and words[0] in QUALIFIERS:
        words = words[1:]
    return "_".join(words)


def is_test(name: str) -> bool:
    return zlib.crc32(family(name).encode()) % TEST_MODULUS == 0


def names(split: Literal["train", "test"], folder: Path = HOUSEHOLD) -> list[str]:
    """The watertight objects of one split, sorted."""
    manifest = json.loads((folder / "manifest.json").read_text())
    wanted = split == "test"
    return sorted(o["name"] for o in manifest if o["watertight"] and is_test(o["name"]) == wanted)


def mesh(name: str, folder: Path = HOUSEHOLD) -> trimesh.Trimesh:
    """One object as it lies in the set: metres, on z = 0, centred in x and y."""
    return trimesh.load(folder / f"{name}.ply", force="mesh")
