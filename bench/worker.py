"""One benchmark worker process per tool: run.py sends it one JSON request a line, it answers one.

Request:  {"map": path, "spec": {...}, "check": bool}
Answer:   {"ok": true, "seconds": wall time of the call, "parts": {...}, "rchar": bytes read by the
          call (from /proc/self/io), "diff": [...] (with check: how the peer's data differ from
          leafcube's; [] = identical)} or {"ok": false, "error": "Type: message"}

A tool that crashes (even in C++) takes down only its own worker; run.py records the failure and
starts a new worker for the next map. Everything a library prints goes to stderr (a log file), so
stdout carries only answers. Imports happen at start-up, not inside a timed call.
"""

from __future__ import annotations

import gc
import json
import os
import sys
import time
import traceback
import warnings
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
warnings.simplefilter("ignore")


def main() -> int:
    tool = sys.argv[1]
    answers = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # anything printed by a library goes to the log, not into the protocol
    sys.stdout = sys.stderr
    from bench import tools

    preload = {
        "srctools": "srctools.bsp",
        "bsp_tool": "bsp_tool",
        "valvebsp": "valvebsp",
        "sourcepp": "sourcepp",
        "sourcepp_raw": "sourcepp",
        "floor_zstd": "zstandard",
    }
    try:
        if tool in preload:
            __import__(preload[tool])
        import leafcube.build  # noqa: F401  (the reference and leafcube itself)

        fn = tools.TOOLS[tool]
    except Exception as exc:  # not installed, or broken: every request answers with this
        fn = None
        import_error = f"{type(exc).__name__}: {exc}"
    print(json.dumps({"ready": True, "error": None if fn else import_error}), file=answers)
    ctx: dict[str, Any] = {}
    refs: dict[str, Any] = {}
    for line in sys.stdin:
        req = json.loads(line)
        if fn is None:
            print(json.dumps({"ok": False, "error": f"import failed: {import_error}"}), file=answers)
            continue
        path, spec = req["map"], req["spec"]
        gc.collect()
        r0 = tools.rchar()
        t0 = time.perf_counter()
        try:
            extracted, parts = fn(path, spec, ctx)
        except BaseException as exc:  # a peer failing is data, not a crash
            if isinstance(exc, KeyboardInterrupt):
                raise
            msg = f"{type(exc).__name__}: {exc}".splitlines()[0][:300]
            traceback.print_exc()
            print(json.dumps({"ok": False, "error": msg}), file=answers)
            continue
        seconds = time.perf_counter() - t0
        rchar = tools.rchar() - r0
        answer: dict[str, Any] = {"ok": True, "seconds": seconds, "parts": parts, "rchar": rchar}
        if req.get("check") and extracted is not None:
            if path not in refs:
                refs[path] = tools.reference(path, spec["flavour"])
            answer["diff"] = tools.compare(refs[path], extracted)
        del extracted
        print(json.dumps(answer), file=answers)
    return 0


if __name__ == "__main__":
    sys.exit(main())
