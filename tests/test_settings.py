"""Service settings: a file, the environment and the command line, in that order."""

from __future__ import annotations

import subprocess
import sys

import pytest

from shapegrasp.platform import keys
from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.platform.settings import load_settings
from shapegrasp.schemas import Empty
from shapegrasp.services.completion.infer import InferenceConfig
from shapegrasp.services.completion.service import CompletionSettings
from shapegrasp.services.perception.service import PerceptionSettings
from shapegrasp.services.viewer.service import ViewerSettings

from .conftest import wait_until


def test_the_command_line_beats_the_environment_which_beats_the_file(tmp_path):
    file = tmp_path / "viewer.toml"
    file.write_text('host = "0.0.0.0"\nport = 9000\n')
    assert load_settings(ViewerSettings, "viewer", file, environ={}).port == 9000
    environ = {"SHAPEGRASP_VIEWER_PORT": "9100"}
    from_env = load_settings(ViewerSettings, "viewer", file, environ=environ)
    assert (from_env.host, from_env.port) == ("0.0.0.0", 9100)
    assert load_settings(ViewerSettings, "viewer", file, ["port=9200"], environ).port == 9200


def test_a_core_tuning_field_is_set_from_a_file_table_or_a_dotted_override(tmp_path):
    file = tmp_path / "completion.toml"
    file.write_text("[inference]\nsteps = 40\npitch = 0.004\n")
    settings = load_settings(CompletionSettings, "completion", file, ["inference.steps=50"], {})
    assert (settings.inference.steps, settings.inference.pitch) == (50, 0.004)
    assert settings.inference.lr == InferenceConfig().lr
    tracking = load_settings(PerceptionSettings, "perception", None, ["tracking.voxel=0.005"], {})
    assert tracking.tracking.voxel == 0.005


@pytest.mark.parametrize(
    ("model", "overrides", "words"),
    [
        (CompletionSettings, ["inference.stepz=40"], "inference.stepz: Unexpected keyword"),
        (CompletionSettings, ["inference.steps=many"], "inference.steps: Input should be"),
        (PerceptionSettings, ["held_min_fitness.x=1"], "held_min_fitness: Input should be a valid"),
    ],
)
def test_a_bad_tuning_field_is_refused_naming_its_group(model, overrides, words):
    with pytest.raises(InvalidRequest, match=words):
        load_settings(model, model.__name__, None, overrides, {})


@pytest.mark.parametrize(
    ("file_text", "overrides", "words"),
    [
        (None, ["port=-1"], "invalid viewer settings: port"),
        (None, ["colour=red"], "colour: Extra inputs are not permitted"),
        (None, ["port"], "expected FIELD=VALUE"),
        ("[not toml", [], "is not valid"),
    ],
)
def test_bad_settings_get_an_error_naming_them(tmp_path, file_text, overrides, words):
    file = None
    if file_text is not None:
        file = tmp_path / "viewer.toml"
        file.write_text(file_text)
    with pytest.raises(InvalidRequest, match=words):
        load_settings(ViewerSettings, "viewer", file, overrides, environ={})


def test_a_worker_shows_its_settings_in_info_and_refuses_bad_ones(hub, endpoint, spawn, tmp_path):
    common = ("--connect", endpoint, "--data-dir", str(tmp_path))
    spawn("worker", "planner", "--instance-id", "p1", "--set", "poll_s=0.5", *common)
    wait_until(lambda: ("planner", "p1") in hub.members(), 60, "the planner")
    info = hub.call(keys.INFO, Empty(), service="planner", instance_id="p1")
    assert info.settings == {"poll_s": 0.5}
    bad = subprocess.run(
        [sys.executable, "-m", "shapegrasp", "worker", "planner", "--set", "poll_s=-1", *common],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and "poll_s: Input should be greater than 0" in bad.stderr
