"""Fallback for `make bench` when `pip install -e '.[test,bench]'` fails as a whole: install the
`bench` extra's packages one at a time, so one peer that cannot be installed here does not stop
the others (run.py then records that peer as not installed instead of leaving it out)."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    extra = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]["bench"]
    failed = []
    for requirement in extra:
        rc = subprocess.run(
            [sys.executable, "-m", "pip", "install", "--quiet", "--disable-pip-version-check", requirement]
        ).returncode
        if rc != 0:
            failed.append(requirement)
    if failed:
        print(
            f"bench: could not install {', '.join(failed)}; the benchmark records them as not installed",
            file=sys.stderr,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
