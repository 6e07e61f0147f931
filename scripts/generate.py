"""Write (or with --check, compare) every copy of the sidecar declaration: ``make generate``.

See :mod:`leafcube.sidecar.generate` for what is generated from what.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from leafcube.sidecar.generate import JS_PATH, README_PATH, ROOT, SCHEMA_PATH, generated


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="scripts/generate.py",
        description="Write (or with --check, compare) the copies of the sidecar declaration: "
        f"{JS_PATH}, {SCHEMA_PATH} (counts, arrays, version rules) and the {README_PATH} table.",
    )
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 when a file differs")
    parser.add_argument("--root", type=Path, default=ROOT, help="the checkout (default: %(default)s)")
    args = parser.parse_args(argv)
    stale = []
    for path, text in generated(args.root).items():
        full = args.root / path
        if full.exists() and full.read_text(encoding="utf-8") == text:
            continue
        stale.append(path)
        if not args.check:
            full.write_text(text, encoding="utf-8")
    for path in stale:
        print(f"{path}: {'differs from the declaration' if args.check else 'written'}", file=sys.stderr)
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
