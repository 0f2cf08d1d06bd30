"""The REST API keeps the contract its OpenAPI document states, as the field's contract fuzzer
checks it: schemathesis, every check, over HTTP against the real API process."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from .conftest import answers, free_port, wait_until

pytestmark = pytest.mark.slow(seconds=30)  # a real API process, fuzzed for 20 seconds

ROOT = Path(__file__).resolve().parents[1]
FUZZER = Path(sys.executable).parent / "st"


def test_schemathesis_finds_no_failure_with_every_check(spawn, tmp_path, box):
    port = free_port()
    spawn("api", "--port", str(port), "--data-dir", str(tmp_path / "runs"))
    api = f"http://127.0.0.1:{port}"
    with httpx.Client(base_url=api, timeout=5) as client:
        wait_until(lambda: answers(client), 60, "the API to answer")
        created = client.post("/runs", json={"object": str(box)})  # no orchestrator: it waits
        assert created.status_code == 202, created.text
    config = tmp_path / "schemathesis.toml"
    known_run = f'\n[parameters]\nrun_id = "{created.json()["run_id"]}"\n'
    config.write_text((ROOT / "schemathesis.toml").read_text() + known_run)
    fuzzed = subprocess.run(
        [
            str(FUZZER),
            "--config-file",
            str(config),
            "run",
            f"{api}/openapi.json",
            "--checks",
            "all",
            "--max-examples",
            "50",
        ],
        capture_output=True,
        text=True,
        timeout=240,
        cwd=tmp_path,  # where it keeps its example database
    )
    assert fuzzed.returncode == 0, fuzzed.stdout[-6000:]
    assert "passed" in fuzzed.stdout
