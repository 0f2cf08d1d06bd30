"""What runs leave for people: the bench's tables and plots, the viewer's page and recording."""

from __future__ import annotations

import shutil
import time

import numpy as np
import pytest
from PIL import Image

from shapegrasp import keys
from shapegrasp.bench import BenchConfig, run_bench
from shapegrasp.schemas import Empty
from shapegrasp.tables import Result, write_summary
from shapegrasp.transport import NetworkConfig, Node

from .conftest import SMALL, finished, start_run, wait_until

pytestmark = pytest.mark.slow  # every test here runs real service processes


def test_bench_writes_its_tables_and_plots_and_resumes_without_rerunning(
    cluster, api, box, tmp_path
):
    config = BenchConfig(
        [box], "robotiq_2f85", runs=1, max_iters=1, out=tmp_path / "bench", planner_samples=30
    )
    base = f"http://127.0.0.1:{cluster.api_port}"
    done = run_bench(config, base)
    [(_, run), (_, bound)] = done
    assert run.state == "succeeded" and bound.state == "succeeded", (run.error, bound.error)
    variants = run.iterations[0].variants if run.iterations[0].mesh else run.initial.variants
    assert {"visual_only", "tactile", "visuo_haptic", "convex_hull", "mirror"} <= set(variants)
    assert bound.request.plan_on_ground_truth and len(bound.iterations) == 1
    results = [Result("box", 0, False, run), Result("box", 0, True, bound)]
    written = write_summary(results, config.out, "shapegrasp bench --objects box.obj")
    summary = (config.out / "summary.md").read_text()
    assert (
        "| visuo_haptic |" in summary and "| box | 1 |" in summary and "| **all** | 1 |" in summary
    )
    held = sum(bool(it.grasp_success) for it in run.iterations)  # every attempt by its outcome
    assert f"| the completed shape | {len(run.iterations)} | {held} |" in summary, summary
    o_0 = run.initial.metrics.chamfer_mm
    assert f"| box | 0 | {o_0:.2f} |" in summary  # O_0 to the final shape, per run
    for png in written[1:]:
        assert png.read_bytes().startswith(b"\x89PNG") and png.stat().st_size > 10_000
    runs_before = len(api.get("/runs").json())
    again = run_bench(config, base)
    assert [s.run_id for _, s in again] == [s.run_id for _, s in done]
    assert len(api.get("/runs").json()) == runs_before


def test_the_viewer_page_draws_the_last_run_and_its_snapshot_and_recording_are_kept(
    cluster, api, box, tmp_path
):
    assert shutil.which("chromium") and shutil.which("chromedriver"), "`make browser` first"
    from selenium import webdriver
    from selenium.webdriver.common.by import By

    status = finished(api, start_run(api, {"object": str(box), **SMALL}))
    url = api.get(f"/runs/{status.run_id}").json()["viewer"]
    assert url == f"http://127.0.0.1:{cluster.viewer_port}"
    with Node(NetworkConfig(connect=[cluster.zenoh_endpoint])) as node:
        assert node.reachable(keys.VIEWER_STATE, 10.0)  # a new session learns the routes first
        state = node.call(keys.VIEWER_STATE, Empty(), 10.0)
    last = status.iterations[-1].iteration
    assert f"/runs/{status.run_id}/iteration_{last}/mesh" in state.nodes
    assert f"/runs/{status.run_id}/iteration_{last}/executed" in state.nodes

    options = webdriver.ChromeOptions()
    for argument in (
        "--headless=new",
        "--no-sandbox",
        "--window-size=1200,800",
        "--enable-unsafe-swiftshader",
        "--use-angle=swiftshader",
    ):
        options.add_argument(argument)
    service = webdriver.ChromeService(executable_path=shutil.which("chromedriver"))
    driver = webdriver.Chrome(options=options, service=service)
    try:
        driver.get(url)
        wait_until(lambda: driver.find_elements(By.TAG_NAME, "canvas"), 60, "the 3D canvas")
        time.sleep(5)  # the scene arrives over the viewer's websocket, then renders
        screenshot = tmp_path / "viewer.png"
        driver.save_screenshot(str(screenshot))
    finally:
        driver.quit()
    pixels = np.asarray(Image.open(screenshot).convert("RGB"), dtype=float)
    height, width, _ = pixels.shape
    centre = pixels[height // 4 : 3 * height // 4, width // 4 : 3 * width // 4]  # the 3D view
    assert centre.std() > 10 and len(np.unique(centre.reshape(-1, 3), axis=0)) > 100
    folder = cluster.data_dir / status.run_id
    wait_until(lambda: (folder / "recording.viser").is_file(), 20, "the recording")
    assert (folder / "snapshot.png").read_bytes().startswith(b"\x89PNG")
