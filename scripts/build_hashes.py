"""The sha256 of every file a build writes, for every shared map, compression and flavour: run it in two
checkouts and compare the outputs to show a change keeps the sidecars bit for bit.

    git worktree add /tmp/before REV
    .venv/bin/python scripts/build_hashes.py --checkout /tmp/before > before.json
    .venv/bin/python scripts/build_hashes.py > after.json     # this checkout
    .venv/bin/python scripts/build_hashes.py --compare before.json after.json

A build that is refused records its error instead of hashes, so refusals are compared too. Writes nothing.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=Path, default=ROOT.parent / "shared" / "maps", help="default: %(default)s")
    parser.add_argument("--checkout", type=Path, help="build with the package of this checkout (default: this one)")
    parser.add_argument("--compare", nargs=2, type=Path, metavar=("BEFORE", "AFTER"), help="compare two outputs")
    args = parser.parse_args()
    if args.compare:
        before, after = (json.loads(p.read_text()) for p in args.compare)
        differ = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
        print(f"{len(before.keys() | after.keys()) - len(differ)} of {len(before.keys() | after.keys())} builds equal")
        for key in differ:
            print(f"  differs: {key}")
        return 1 if differ else 0
    checkout = (args.checkout or ROOT).resolve()
    if (checkout / "pipeline" / "build.py").is_file():  # from before the package was named leafcube
        sys.path.insert(0, str(checkout))
        from pipeline.build import build_in_memory  # type: ignore[import-not-found]
        from pipeline.errors import LeafcubeError  # type: ignore[import-not-found]
    else:
        sys.path.insert(0, str(checkout / "pipeline"))
        from leafcube.build import build_in_memory
        from leafcube.errors import LeafcubeError
    maps = sorted(args.maps.glob("*.bsp")) + sorted(args.maps.glob("edge/*.bsp"))
    if not maps:
        print(f"build_hashes: no maps in {args.maps}", file=sys.stderr)
        return 1
    out: dict[str, object] = {}
    for path in maps:
        for compression in ("none", "zstd"):
            for flavour in ("auto", "hdr", "ldr"):
                key = f"{path.name}/{compression}/{flavour}"
                try:
                    built = build_in_memory(path, flavour=flavour, compression=compression)  # type: ignore[arg-type]
                except LeafcubeError as exc:
                    out[key] = f"{type(exc).__name__}: {exc}"
                    continue
                out[key] = {name: hashlib.sha256(data).hexdigest() for name, data in built.files.files.items()}
    print(json.dumps(out, indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
