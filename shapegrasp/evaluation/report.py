"""What a bench reports for the documents: its headline rows and full tables, with how they
were made.

A bench given `--report DIR` writes one `BenchReport` as `DIR/<area>-<name>.json`; the
repository keeps them in `docs/results/`, and `make docs` shows them in README.md (one
headline table per area) and docs/results.md (every report's full tables). Nobody edits a
result by hand: a new bench run writes its file anew.

    report = BenchReport(area="startup", name="cold-warm", rows={"cold": {"ready s": "3.3"}},
                         command="python bench/startup.py --report docs/results")
    save(report, Path("docs/results"))
"""

from __future__ import annotations

import datetime
import os
import platform
import re
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

Area = Literal["completion", "planner", "grasp", "speed", "touch", "scenes", "startup"]
AREAS: dict[Area, str] = {
    "completion": "Shape completion",
    "planner": "The planner against the authors' planner",
    "grasp": "Grasp success with the arm",
    "speed": "Time to the first grasp",
    "touch": "Touches after the hold",
    "scenes": "Several objects on the table",
    "startup": "Start-up",
}
RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"
"""the reports the repository carries"""


class BenchReport(BaseModel):
    model_config = ConfigDict(extra="forbid")

    area: Area
    name: str = Field(pattern=r"^[a-z0-9_\-]+$", description="unique within its area")
    rows: dict[str, dict[str, str]] = Field(
        description="headline rows: label → column → formatted value"
    )
    details: str = Field("", description="the full tables, Markdown")
    command: str
    machine: str = Field(default_factory=lambda: machine())
    date: str = Field(default_factory=lambda: datetime.date.today().isoformat())


def machine() -> str:
    """The CPU and the float kernels torch chose on it: a run repeats to the last digit only
    where both are the same, since other kernels round the completion's sums otherwise and
    contact physics can turn that into another grasp."""
    import torch  # here, not at import: rendering the documents needs no torch

    cpuinfo = Path("/proc/cpuinfo")
    model = platform.processor() or platform.machine()
    if cpuinfo.is_file() and (found := re.search(r"model name\s*:\s*(.+)", cpuinfo.read_text())):
        model = found.group(1).strip()
    kernels = torch.backends.cpu.get_cpu_capability()
    return f"{model}, {os.cpu_count()} CPUs, torch {torch.__version__} with {kernels} kernels"


def save(report: BenchReport, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{report.area}-{report.name}.json"
    path.write_text(report.model_dump_json(indent=2) + "\n")
    return path


def load(folder: Path = RESULTS) -> list[BenchReport]:
    """Every report in `folder`, by area and then name."""
    found = [BenchReport.model_validate_json(p.read_text()) for p in folder.glob("*.json")]
    order = list(AREAS)
    return sorted(found, key=lambda r: (order.index(r.area), r.name))


def headline(area: Area, reports: list[BenchReport]) -> str:
    """One table of every headline row of `area`, and the commands that printed them."""
    mine = [r for r in reports if r.area == area]
    if not mine:
        return "No bench has reported yet.\n"
    columns = list(dict.fromkeys(c for r in mine for row in r.rows.values() for c in row))
    lines = ["| | " + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
    for report in mine:
        for label, row in report.rows.items():
            lines.append(f"| {label} | " + " | ".join(row.get(c, "") for c in columns) + " |")
    lines.append("")
    lines += [f"`{r.command}` ({r.machine}, {r.date})" for r in mine]
    return "\n".join(lines) + "\n"


def full(reports: list[BenchReport]) -> str:
    """Every area's headline table, then each report's full tables."""
    parts = []
    for area, title in AREAS.items():
        parts.append(f"## {title}\n\n{headline(area, reports)}")
        for report in (r for r in reports if r.area == area and r.details):
            parts.append(f"### {report.name}\n\n`{report.command}`\n\n{report.details.strip()}\n")
    return "\n".join(parts)
