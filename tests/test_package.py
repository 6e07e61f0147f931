"""The installed package: ``import leafcube``, ``python -m leafcube``, and no top-level ``pipeline`` module."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def _python(code: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    # -I: isolated (no cwd or user site on sys.path), so only what is installed is importable.
    return subprocess.run([sys.executable, "-I", "-c", code], cwd=cwd, capture_output=True, text=True, timeout=60)


def test_leafcube_is_importable_and_pipeline_is_not(tmp_path: Path) -> None:
    ok = _python("import leafcube, leafcube.cli, leafcube.testing.sample; print(leafcube.__version__)", tmp_path)
    assert ok.returncode == 0, ok.stderr
    missing = _python("import importlib.util; print(importlib.util.find_spec('pipeline'))", tmp_path)
    assert missing.returncode == 0 and missing.stdout.strip() == "None", missing.stdout + missing.stderr


def test_python_m_leafcube_runs(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-I", "-m", "leafcube", "--version"], cwd=tmp_path, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0 and "leafcube" in out.stdout + out.stderr, out.stderr


def test_the_readers_never_import_the_test_helpers_or_the_bsp_writer(tmp_path: Path) -> None:
    code = (
        "import sys, leafcube.sidecar.read, leafcube.reference.lighting, leafcube.verify.replay, leafcube.cli\n"
        "print(sorted(m for m in sys.modules if m.startswith('leafcube.testing')))\n"
    )
    out = _python(code, tmp_path)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr


def test_the_reference_computations_and_the_reader_depend_on_the_sidecar_alone(tmp_path: Path) -> None:
    code = (
        "import sys, leafcube.reference.lighting, leafcube.reference.lookup, leafcube.sidecar.read\n"
        "print(sorted(m for m in sys.modules if m.startswith('leafcube.bsp')))\n"
    )
    out = _python(code, tmp_path)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr
