"""The ``grip`` console entry point."""

import subprocess
from pathlib import Path

from tests.test_sequence import make_sequence

GRIP = Path(__file__).resolve().parents[1] / ".venv" / "bin" / "grip"


def _grip(*args: str) -> subprocess.CompletedProcess:
    import shutil
    import sys

    exe = str(GRIP) if GRIP.exists() else shutil.which("grip")
    cmd = [exe, *args] if exe else [sys.executable, "-m", "grip.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


def test_help_lists_the_stages():
    out = _grip("--help")
    assert out.returncode == 0
    for stage in ("demo", "body-info", "body-assets", "clean-mesh", "sensors", "render", "validate"):
        assert stage in out.stdout


def test_validate_reports_good_and_bad_files(tmp_path):
    from grip.data.sequence import write_sequence

    good = write_sequence(make_sequence(), tmp_path / "good.h5")
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not hdf5")
    ok = _grip("validate", str(good))
    assert ok.returncode == 0 and "12 frames" in ok.stdout
    fail = _grip("validate", str(good), str(bad))
    assert fail.returncode == 1 and str(bad) in fail.stderr


def test_body_info_reports_closed_hands():
    import json

    out = _grip("body-info")
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    assert info["model"] == "anny" and info["hands"]["right"]["watertight"]
    assert info["hands"]["left"]["finger_joints"][0] == "finger1-1.L"
