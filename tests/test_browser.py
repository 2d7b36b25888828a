"""The dataset report in a real browser: headless Chromium (Debian ``chromium``, ``tests/browser.py``) opens
``summary.html`` of a tiny real results folder (``grip metrics``, ``grip check-physics``, ``grip render``,
``grip report``) and a Snakemake report of the same preview; no console errors, every image and video loads.

The previews are what ``grip render`` writes: H.264 (High profile) in yuv420p from imageio-ffmpeg's libx264,
with the ``moov`` box after ``mdat`` (no faststart; for ``file://`` pages that costs nothing). Debian's
chromium (156) decodes them: the ``<video>`` reaches ``readyState`` 4 with its real size and duration, and its
first frame is painted in the screenshot (checked inside the element's box, on the page's black video background).
Screenshots are kept in ``tests/artifacts/`` (git-ignored) and under pytest's tmp path.
Skipped only where no ``chromium`` is on PATH.
"""

from __future__ import annotations

import grip  # noqa: F401  (first: sets OMP_WAIT_POLICY)

# isort: split
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image

from grip.data.sequence import write_sequence
from grip.demo import BOX_HALF, make_demo_sequence
from grip.evaluate.report import PLOTS
from tests.browser import PageReport, find_chromium, open_page
from tests.test_evaluate import palm_sequence, run_cli, scene

__all__ = ["scene"]  # the fixture

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = Path(__file__).resolve().parent / "artifacts"
SEQ = "demo_reach_box"
PREVIEW_SIZE = (320, 240)
PREVIEW_FRAMES = 45

pytestmark = pytest.mark.skipif(find_chromium() is None, reason="no chromium on PATH (apt-get install chromium)")


def keep_artifact(report: PageReport, tmp_path: Path, name: str) -> Path:
    """Copy the screenshot to ``tests/artifacts/<name>`` and under ``tmp_path``; the artefact's path."""
    ARTIFACTS.mkdir(exist_ok=True)
    shutil.copyfile(report.screenshot, tmp_path / name)
    shutil.copyfile(report.screenshot, ARTIFACTS / name)
    return ARTIFACTS / name


def video_stream(path: Path) -> str:
    """The video stream line ffmpeg prints for ``path`` (imageio-ffmpeg's binary; no ffprobe in its wheel)."""
    import imageio_ffmpeg

    out = subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)], capture_output=True, text=True, timeout=60
    )
    return next(line.strip() for line in out.stderr.splitlines() if "Video:" in line)


def assert_frame_painted(path: Path, box: dict[str, float]) -> None:
    """The upper part of the element's ``box`` in the screenshot (above the controls) is not the black video
    background: the decoded frame was drawn."""
    with Image.open(path) as image:
        x, y, w, h = (round(box[k]) for k in ("x", "y", "width", "height"))
        pixels = np.asarray(image.convert("L").crop((x, y, x + w, y + int(0.6 * h))), dtype=np.float64)
    assert pixels.size and pixels.mean() > 60, f"video frame not painted (mean {pixels.mean():.1f} in {box})"


def assert_screenshot(path: Path, size: tuple[int, int]) -> None:
    """A PNG of the window's size that is not one flat colour."""
    with Image.open(path) as image:
        assert image.size == size
        pixels = np.asarray(image.convert("L"), dtype=np.float64)
    assert pixels.std() > 5, "blank screenshot"


@pytest.fixture(scope="module")
def results(scene, anny, tmp_path_factory) -> Path:
    """``results/toy`` as the workflow lays it out: metrics/ and physics/ of one sequence, and its preview by
    ``grip render`` (the demo's flat input hands beside its ground truth, 320 x 240, 30 frames)."""
    root = tmp_path_factory.mktemp("browser") / "results" / "toy"
    inputs = root / "input"
    palm = write_sequence(palm_sequence(anny, 30), inputs / "palm.h5")
    run_cli("metrics", palm, "--mesh", scene / "box.ply", "--out", root / "metrics" / f"{SEQ}.json")
    run_cli(
        "check-physics",
        palm,
        "--mesh",
        scene / "box.ply",
        "--out",
        root / "physics" / f"{SEQ}.json",
        "--max-frames",
        "2",
        "--no-gravity-world",
    )
    demo, _, _ = make_demo_sequence(anny, n_frames=PREVIEW_FRAMES)
    sequence = write_sequence(demo, inputs / f"{SEQ}.h5")
    trimesh.creation.box(extents=2 * BOX_HALF).export(inputs / "box.ply")
    previews = root / "previews"
    run_cli(
        "render",
        sequence,
        "--mesh",
        inputs / "box.ply",
        "--mp4",
        previews / f"{SEQ}.mp4",
        "--png",
        previews / f"{SEQ}.png",
        "--width",
        PREVIEW_SIZE[0],
        "--height",
        PREVIEW_SIZE[1],
    )
    (previews / f".{SEQ}.tmp-123.mp4").write_bytes(b"")  # a renderer's partial file: not a preview
    return root


def test_the_preview_is_h264_yuv420p(results):
    stream = video_stream(results / "previews" / f"{SEQ}.mp4")
    assert "h264" in stream and "yuv420p" in stream and f"{PREVIEW_SIZE[0]}x{PREVIEW_SIZE[1]}" in stream, stream


def test_the_report_page_shows_plots_and_previews_in_chromium(results, tmp_path):
    out = results / "report"
    run_cli("report", "--results", results, "--dataset", "toy", "--out", out)
    page = (out / "summary.html").read_text()
    assert re.findall(r"<video controls muted preload='metadata' src='([^']+)'", page) == [f"../previews/{SEQ}.mp4"]
    assert sorted(re.findall(r"<img src='([^']+)'", page)) == sorted([*PLOTS, f"../previews/{SEQ}.png"])
    assert len(re.findall("<figcaption>", page)) == len(PLOTS) + 2  # every plot, video and contact sheet
    assert f"](../previews/{SEQ}.mp4)" in (out / "summary.md").read_text()
    assert not re.search(r"(src|href)=['\"]?(https?:)?//", page), "the page must render offline"

    size = (1280, 4200)
    report = open_page(out / "summary.html", tmp_path / "shot.png", size=size)
    assert report.problems() == [], "\n".join(report.problems() + report.console)
    images = {Path(m["src"]).name: m for m in report.media if m["tag"] == "img"}
    assert sorted(images) == sorted([*PLOTS, f"{SEQ}.png"])
    (video,) = [m for m in report.media if m["tag"] == "video"]
    assert video["src"] == (results / "previews" / f"{SEQ}.mp4").as_uri()
    # Media delay the load event until their first frame is decoded (or they fail): >= 2 is a decoded H.264 frame.
    assert video["ready_state"] >= 2 and video["error"] is None, video
    assert (video["width"], video["height"]) == PREVIEW_SIZE
    assert video["duration"] == pytest.approx(PREVIEW_FRAMES / 30, abs=0.05)
    assert "toy: evaluation report" in report.text and "Preview of demo_reach_box" in report.text
    assert_screenshot(report.screenshot, size)
    assert video["box"]["y"] + video["box"]["height"] <= size[1], "the video is below the screenshot"
    assert_frame_painted(report.screenshot, video["box"])
    print(
        f"screenshot: {keep_artifact(report, tmp_path, 'report_screenshot.png')} (page {report.height} px tall, "
        f"browser {report.seconds} s)"
    )


SNAKEFILE = """
rule all:
    input:
        "previews/{seq}.mp4",
        "report/metrics.png",


rule preview:
    input:
        mp4="{results}/previews/{{sequence}}.mp4",
        png="{results}/previews/{{sequence}}.png",
    output:
        mp4=report("previews/{{sequence}}.mp4", caption="{captions}/preview.rst", category="Previews",
                   subcategory="{{sequence}}"),
        png=report("previews/{{sequence}}.png", caption="{captions}/contact_sheet.rst", category="Previews",
                   subcategory="{{sequence}}"),
    shell:
        "cp {{input.mp4}} {{output.mp4}} && cp {{input.png}} {{output.png}}"


rule plots:
    input:
        "{results}/report/metrics.png",
    output:
        report("report/metrics.png", caption="{captions}/metrics.rst", category="Summary"),
    shell:
        "cp {{input}} {{output}}"
"""


def _snakemake(workdir: Path, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    cmd = [
        sys.executable,
        "-m",
        "snakemake",
        "--snakefile",
        str(workdir / "Snakefile"),
        "--directory",
        str(workdir),
        "--cores",
        "1",
        *args,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)


def test_the_snakemake_report_of_the_previews_opens_in_chromium(results, tmp_path):
    """A two-rule Snakefile declares the preview and a plot with the workflow's captions as ``report()`` outputs;
    ``snakemake --report`` packs them into one self-contained page (React app, media as data URIs, shown on
    click): it renders without console errors and fetches nothing from the network. Its screenshot is taken
    under virtual time, so that Tailwind's runtime CSS has styled it."""
    if not (results / "report" / "metrics.png").is_file():
        run_cli("report", "--results", results, "--dataset", "toy", "--out", results / "report")
    snakefile = SNAKEFILE.format(seq=SEQ, results=results, captions=ROOT / "workflow" / "report")
    (tmp_path / "Snakefile").write_text(snakefile)
    run = _snakemake(tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    made = _snakemake(tmp_path, "--report", str(tmp_path / "report.html"))
    assert made.returncode == 0, made.stderr[-3000:]
    packed = (tmp_path / "report.html").read_text(errors="replace")
    assert f"data:video/mp4;charset=utf8;filename={SEQ}.mp4" in packed and "Side-by-side preview" in packed

    size = (1280, 900)
    report = open_page(tmp_path / "report.html", tmp_path / "snakemake_shot.png", size=size, screenshot_budget_ms=5000)
    assert report.probed and report.errors == [] and report.not_loaded == [], report.problems() + report.console
    assert report.external == [], report.external  # its only console line: Tailwind's "not in production" warning
    assert "Previews" in report.text and "Summary" in report.text, report.text[:2000]
    assert_screenshot(report.screenshot, size)
    print(f"screenshot: {keep_artifact(report, tmp_path, 'snakemake_report_screenshot.png')}")


def test_the_runner_reports_what_failed(tmp_path):
    """A page with a missing image, a file that is no video, a console error and an uncaught exception: each is
    reported (the runner can fail)."""
    (tmp_path / "not_a_video.mp4").write_text("plain text")
    page = tmp_path / "broken.html"
    page.write_text(
        "<!DOCTYPE html><html><head><title>broken</title></head><body><img src='missing.png'>"
        "<video preload='metadata' src='not_a_video.mp4'></video><script>console.error('boom');"
        "setTimeout(() => undefinedFunction(), 1);</script></body></html>"
    )
    report = open_page(page, tmp_path / "broken.png", size=(400, 300))
    assert report.probed and report.title == "broken"
    assert [m["tag"] for m in report.not_loaded] == ["img", "video"]
    assert report.not_loaded[1]["error"]["code"] == 4  # MEDIA_ERR_SRC_NOT_SUPPORTED
    joined = "\n".join(report.errors)
    for text in ("console.error: boom", "undefinedFunction is not defined", "missing.png", "not_a_video.mp4"):
        assert text in joined, joined
    assert any("boom" in line for line in report.console)  # Chromium's own log has it too
