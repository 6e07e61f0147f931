"""Render bench/results.json into bench/results.md and bench/scaling.png (no measuring here).

results.md is rewritten whole; what other tools measure lives in files of their own that it links to
(bench/consistency.md, written by `make consistency`), so a bench run erases none of it.

`python bench/run.py --report-only` re-renders from the last results.json.
"""

from __future__ import annotations

import statistics
from pathlib import Path
from typing import Any

PEER_LABEL = {
    "srctools": "srctools",
    "bsp_tool": "bsp_tool",
    "valvebsp": "valvebsp",
    "sourcepp": "sourcepp (typed API)",
    "sourcepp_raw": "sourcepp (raw lumps + numpy)",
}
PEERS = list(PEER_LABEL)
NUMPY_KEY = "python -c 'import numpy'"  # the whole-process baselines, as run.py names them
PIPELINE_KEY = "python -c 'import leafcube.build'"


# --------------------------------------------------------------------------------------------------
# formatting helpers


def ms(s: dict[str, float] | None, digits: int | None = None) -> str:
    """'median (min–max)' in milliseconds."""
    if not s:
        return "–"
    med, lo, hi = (s[k] * 1e3 for k in ("median", "min", "max"))

    def f(v: float) -> str:
        d = digits if digits is not None else (3 if v < 1 else 2 if v < 10 else 1 if v < 100 else 0)
        return f"{v:.{d}f}"

    return f"{f(med)} ({f(lo)}–{f(hi)})" if s.get("n", 1) > 1 else f"{f(med)} (1 run)"


def med(s: dict[str, float] | None) -> float | None:
    return s["median"] if s else None


def ratio(a: float | None, b: float | None, digits: int = 2) -> str:
    if a is None or b is None or b == 0:
        return "–"
    r = a / b
    return f"{r:.{digits}f}" if r >= 0.01 else f"{r:.4f}"


def per_call(s: dict[str, float]) -> dict[str, float]:
    """A client stats dict in ms -> the seconds dict ms() takes."""
    return {**{k: s[k] / 1e3 for k in ("median", "min", "max")}, "n": s["n"]}


def rate(s: dict[str, float], digits: int) -> str:
    """'median (min–max)' in millions per second."""
    return f"{s['median'] / 1e6:.{digits}f} ({s['min'] / 1e6:.{digits}f}–{s['max'] / 1e6:.{digits}f})"


def kb(n: int | float | None) -> str:
    if n is None:
        return "–"
    if n >= 1 << 20:
        return f"{n / (1 << 20):.1f} MiB"
    return f"{n / 1024:.1f} KiB"


def pct(a: float, b: float) -> str:
    return f"{100 * a / b:.2f}%" if b else "–"


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return out


def medianof(values: list[float]) -> float | None:
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


# --------------------------------------------------------------------------------------------------


def peer_cell(entry: dict[str, Any] | None) -> str:
    if not entry:
        return "–"
    if entry["status"] == "fails":
        return f"**fails** ({short(entry['error'])})"
    cell = ms(entry.get("seconds"))
    if entry["status"] == "misreads":
        cell = f"**wrong data** ({short('; '.join(entry['diff']))}) {cell}"
    return cell


def short(text: str | None, n: int = 70) -> str:
    text = (text or "").replace("|", "/").replace("\n", " ")
    return text if len(text) <= n else text[: n - 1] + "…"


def peer_ok(entry: dict[str, Any] | None) -> bool:
    return bool(entry) and entry["status"] == "ok" and entry.get("seconds") is not None  # type: ignore[index]


def goals(r: dict[str, Any]) -> tuple[list[list[str]], dict[str, Any]]:
    """(rows of the goals table, the numbers behind them). Verdicts use the shared (real) maps."""
    shared = [m["name"] for m in r["maps"] if m["kind"] == "shared"]
    biggest = next((m["name"] for m in reversed(r["maps"]) if m["name"] in r.get("scaling_maps", [])), None)
    ip = r.get("inprocess", {})
    rows: list[list[str]] = []
    facts: dict[str, Any] = {}

    def lc(name: str, key: str = "build") -> float | None:
        return med(ip.get(name, {}).get("leafcube", {}).get(key))

    def peer(name: str, tool: str) -> float | None:
        e = ip.get(name, {}).get(tool)
        return med(e.get("seconds")) if peer_ok(e) else None  # type: ignore[union-attr]

    def per_map(fn: Any) -> list[float]:
        out = []
        for n in shared:
            try:
                v = fn(n)
            except (TypeError, ZeroDivisionError, KeyError):
                v = None
            if v is not None:
                out.append(v)
        return out

    def nohash(n: str) -> float:
        return lc(n) - lc(n, "sha256")  # type: ignore[operator]

    sha_share = medianof(per_map(lambda n: lc(n, "sha256") / lc(n)))
    facts["sha_share"] = sha_share
    fixed = medianof(per_map(lambda n: lc(n)))

    # 1. srctools
    rs = per_map(lambda n: peer(n, "srctools") / lc(n))
    if rs:
        m = statistics.median(rs)
        m_nohash = medianof(per_map(lambda n: peer(n, "srctools") / nohash(n)))
        big = (peer(biggest, "srctools") or 0) / (lc(biggest) or 1) if biggest else None
        facts["srctools_median"] = m
        rows.append(
            [
                "in-process build ≥ 10× faster than srctools (same data)",
                "≥ 10×",
                f"median {m:.1f}× faster (range {min(rs):.1f}–{max(rs):.1f}×, ≥ 10× on {sum(x >= 10 for x in rs)} of "
                f"{len(rs)} maps); {m_nohash:.1f}× without leafcube's source sha256"
                + (f"; {big:.1f}× on the 65k-node map" if big else ""),
                "met" if m >= 10 else f"missed by {10 / m:.1f}×",
                "srctools (Cython) reads the whole file and links Python objects for every node, leaf, face "
                "and brush; on the real maps (≤ 2.1k nodes) that is only a few ms, while leafcube's build has a "
                f"fixed cost of about {(fixed or 0) * 1e3:.1f} ms (median), {100 * (sha_share or 0):.0f}% of it the "
                "sha256 of the whole BSP. "
                "srctools' cost grows faster with the map, hence the larger gap on the generated maps",
            ]
        )
    # 2. sourcepp
    for tool, label in (("sourcepp", "sourcepp (typed API)"), ("sourcepp_raw", "sourcepp (raw lumps + numpy)")):
        rs = per_map(lambda n, tool=tool: lc(n) / peer(n, tool))
        if not rs:
            continue
        m = statistics.median(rs)
        m_nohash = medianof(per_map(lambda n, tool=tool: nohash(n) / peer(n, tool)))
        m_read = medianof(per_map(lambda n, tool=tool: (lc(n, "read") - lc(n, "sha256")) / peer(n, tool)))
        big = (lc(biggest) or 0) / (peer(biggest, tool) or 1) if biggest and peer(biggest, tool) else None
        facts[f"{tool}_median"] = m
        why = (
            (
                "its typed API returns one Python object per plane and node (converted to arrays here), which "
                "costs less than leafcube's fixed overhead on small maps and more on big ones"
            )
            if tool == "sourcepp"
            else (
                "this is sourcepp's C++ lump reader plus `np.frombuffer`: essentially the floor. leafcube "
                "also hashes the file, validates the tree, renumbers it in pre-order, resolves borrowed "
                "ambient, lays out and hashes the buffer and writes the manifest"
            )
        )
        rows.append(
            [
                f"in-process build no slower than {label}",
                "leafcube/sourcepp ≤ 1",
                f"median leafcube/sourcepp {m:.2f} (range {min(rs):.2f}–{max(rs):.2f}); without the source sha256 "
                f"{m_nohash:.2f}; `read_world` alone without it {m_read:.2f}"
                + (f"; 65k-node map {big:.2f}" if big else ""),
                "met"
                if m <= 1
                else f"missed: {m:.1f}× slower" + (" (met on the big generated maps)" if big and big <= 1 else ""),
                why,
            ]
        )
    # 3. floor
    fl = per_map(lambda n: lc(n) / med(ip[n]["floor"]["read"]))
    if fl:
        m = statistics.median(fl)
        facts["floor_median"] = m
        m_nohash = medianof(per_map(lambda n: nohash(n) / med(ip[n]["floor"]["read"])))
        m_hash = medianof(per_map(lambda n: lc(n) / (med(ip[n]["floor"]["read"]) + med(ip[n]["sha256"]["sha256"]))))
        m_z = medianof(
            per_map(
                lambda n: (
                    (lc(n) + lc(n, "compress")) / (med(ip[n]["floor"]["read"]) + med(ip[n]["floor_zstd"]["compress"]))
                )
            )
        )
        floor_ms = medianof(per_map(lambda n: med(ip[n]["floor"]["read"])))
        rows.append(
            [
                "within 2× of the floor",
                "leafcube/floor ≤ 2",
                f"uncompressed: median {m:.0f}× the floor (seek+read of the needed lumps, median "
                f"{(floor_ms or 0) * 1e3:.2f} ms); "
                f"{m_nohash:.0f}× without the source sha256; {m_hash:.1f}× a floor that also hashes the file; "
                f"zstd-{r['zstd_level']} sidecar: {m_z:.2f}× (floor = read + the same zstd call)",
                "missed for the uncompressed build (by "
                f"{m / 2:.0f}×); " + ("met" if m_z and m_z <= 2 else "missed") + " for the compressed one",
                f"the floor is a handful of system calls; leafcube's ~{(fixed or 0) * 1e3:.1f} ms is the sha256 of "
                f"the whole file ({100 * (sha_share or 0):.0f}%) plus per-step Python/numpy overhead (header parse, "
                "struct views, "
                "placeholder checks of both flavours, pre-order walk, per-array sha256, JSON manifest). With zstd both "
                "sides spend most of their time in the same compression call",
            ]
        )
    # 4. whole process
    proc = r.get("process", {}).get("maps", {})
    pt = per_map(lambda n: med(proc[n]["none"]))
    if pt:
        m, hi = statistics.median(pt), max(pt)
        facts["process_median"] = m
        base = r["process"]["baseline"]
        allmaps = [med(v["none"]) for v in proc.values() if v.get("none")]
        rows.append(
            [
                "whole-process single-map `leafcube build` < 0.3 s",
                "< 300 ms",
                f"median {m * 1e3:.0f} ms over the shared maps, slowest {hi * 1e3:.0f} ms; slowest of all maps "
                f"{max(allmaps) * 1e3:.0f} ms",
                "met" if hi < 0.3 else ("met on the median map" if m < 0.3 else f"missed by {m / 0.3:.1f}×"),
                f"start-up is most of it: `python -c pass` {med(base['python -c pass']) * 1e3:.0f} ms, `import numpy` "
                f"{med(base[NUMPY_KEY]) * 1e3:.0f} ms, `import leafcube.build` {med(base[PIPELINE_KEY]) * 1e3:.0f} ms",
            ]
        )
    # 5. size
    size = r.get("size", {})
    # The goal is the whole sidecar (buffer and manifest, both zstd); results from before the manifest was
    # measured compressed give the buffer alone.
    sr = per_map(lambda n: (size[n]["sidecar_zstd"] + size[n].get("manifest_zstd", 0)) / size[n]["bsp"])
    buffer_only = per_map(lambda n: size[n]["sidecar_zstd"] / size[n]["bsp"])
    whole = all("manifest_zstd" in size[n] for n in size)
    if sr:
        m = statistics.median(sr)
        facts["size_median"] = m
        share = per_map(
            lambda n: size[n]["samples_zstd"] / size[n]["sidecar_zstd"] if "samples_zstd" in size[n] else None
        )
        rows.append(
            [
                "compressed sidecar (buffer and manifest, zstd) ≤ 2% of the BSP on the median map"
                if whole
                else "compressed sidecar ≤ 2% of the BSP on the median map",
                "≤ 2%",
                f"median {100 * m:.2f}% (range {100 * min(sr):.2f}–{100 * max(sr):.2f}%; ≤ 2% on "
                f"{sum(x <= 0.02 for x in sr)} of {len(sr)} maps)"
                + (f"; the buffer alone {100 * statistics.median(buffer_only):.2f}%" if whole else ""),
                "met" if m <= 0.02 else f"missed by {100 * (m - 0.02):.2f} percentage points",
                "format 1.3 keeps only the samples a lookup can reach (section 3); what remains is mostly the "
                "ambient samples' colours, RGB bytes with a shared exponent per face, which zstd hardly shrinks"
                + (
                    f" (a median {100 * statistics.median(share):.0f}% of the compressed buffer; the BSP's own "
                    "lumps of the same data compress no better, column zstd/lumps zstd)"
                    if share
                    else ""
                )
                + ", and a manifest of about 2.5 kB compressed (a sha256 per array is a third of it); the ratio "
                "depends on how much of a BSP is geometry, lightmaps and pakfile",
            ]
        )
    # 6. node
    cl = (r.get("client") or {}).get("maps", {})
    fr = per_map(lambda n: cl[n]["findLeafPerS"]["median"])
    cr = per_map(lambda n: cl[n]["cubePerS"]["median"])
    ce = per_map(lambda n: cl[n]["entity"]["cubePerS"]["median"])
    if fr and cr:
        mf, mc = statistics.median(fr), statistics.median(cr)
        facts["node_leaf"], facts["node_cube"] = mf, mc
        big = cl.get(biggest or "", {})
        big_txt = (
            f"; 65k-node map {big['findLeafPerS']['median'] / 1e6:.1f}M and {big['cubePerS']['median'] / 1e6:.2f}M/s"
            if big.get("cubePerS")
            else ""
        )
        one = per_map(lambda n: cl[n]["cubePerS"]["median"] if cl[n]["samples_per_lit_lookup"] <= 1.5 else None)
        many = per_map(lambda n: cl[n]["cubePerS"]["median"] if cl[n]["samples_per_lit_lookup"] >= 10 else None)
        rows.append(
            [
                "Node: ≥ 5M findLeaf/s and ≥ 2M full-cube lookups/s",
                "≥ 5M/s, ≥ 2M/s",
                f"uniform points, median over the shared maps: findLeaf {mf / 1e6:.1f}M/s "
                f"(min {min(fr) / 1e6:.1f}M), full "
                f"cube {mc / 1e6:.2f}M/s (min {min(cr) / 1e6:.2f}M){big_txt}"
                + (f"; at entity origins the cube runs at {statistics.median(ce) / 1e6:.2f}M/s (median)" if ce else ""),
                "findLeaf met; cube " + ("met" if mc >= 2e6 else f"missed by {2e6 / mc:.1f}×"),
                "findLeaf is one plane test per tree level. The cube is a weighted average over every sample "
                "of the leaf: "
                + (
                    f"maps with one sample per leaf run at {statistics.median(one) / 1e6:.1f}M/s, maps whose "
                    "leaves hold "
                    f"10–16 samples at {statistics.median(many) / 1e6:.1f}M/s"
                    if one and many
                    else ""
                ),
            ]
        )
    # 7. replay
    rp = r.get("replay", {})
    rates = {n: v["per_s"]["median"] for n, v in rp.items() if v.get("per_s")}
    if rates:
        first = next(iter(rates))
        m = rates[first]
        facts["replay_median_map"] = (first, m)
        whole = [s for s in r.get("speedups", []) if s["case"].startswith("lookup.lookup")]
        gains = ", ".join(
            f"{g:.2f}× on {Path(s['map']).stem}{' (slower)' if g < 1 else ''}"
            for s in whole
            for g in [s["original_s"] / s["candidate_s"]]
        )
        rows.append(
            [
                "verifier replay ≥ 1M lookups/s",
                "≥ 1M/s",
                f"{first} (median-size shared map): {m / 1e6:.2f}M/s; all replayed maps "
                f"{min(rates.values()) / 1e6:.2f}–{max(rates.values()) / 1e6:.2f}M/s",
                "met" if m >= 1e6 else f"missed by {1e6 / m:.1f}×",
                "`compare` is almost all `lookup()`: the tree walk (numpy, chunked: about a third) and the cubes, "
                "now sampled over all points at once grouped by leaf (a leaf holding ≥ 64 of them broadcasts each "
                "sample instead of gathering it); on real maps uniform points land in leaves with ~16 samples, "
                "each sample 18 float64 products and sums per point"
                + (
                    f". Section 7's per-node plane table (a candidate, not applied) against the lookup: {gains}"
                    if gains
                    else ""
                ),
            ]
        )
    return rows, facts


def nbytes(n: int | float | None) -> str:
    """Bytes, exact below 10 KiB."""
    if n is None:
        return "–"
    return f"{n:,} B" if n < 10 * 1024 else kb(n)


def render_lighting(r: dict[str, Any]) -> list[str]:
    """Section 8: world lighting (sidecar format 1.1)."""
    li = r.get("lighting")
    if not li:
        return []
    order = [m["name"] for m in r["maps"]] + [li.get("sample_map", "")]
    names = [n for n in order if n in li.get("maps", {})]
    kinds = {n: li["maps"][n]["kind"] for n in names}

    def counts(n: str) -> str:
        c = li["maps"][n]["counts"]
        return f"{c.get('lights', 0)} / {c.get('clusters', 0)} / {c.get('visibleLights', 0)}"

    def label(n: str) -> str:
        return f"{n} (sample map)" if kinds[n] == "sample" else n

    lines = [
        "## 8. World lighting (sidecar format 1.1)",
        "",
        "What the 1.1 world lights cost next to the 1.0 ambient cube, on the client, in the Python reference and "
        "verifier, and in bytes. `K / C / M` = lights, clusters and visible-light entries of the map (counts of "
        "the manifest). Every map is built into a 1.1 sidecar here (`build_in_memory`); the sample map is "
        "`leafcube sample`'s (pipeline/leafcube/testing/sample.py). No goal was set for world lighting: this "
        "section reports numbers and ratios only.",
        "",
    ]
    errors = li.get("errors", {})

    # Node
    cl = li.get("client")
    lines += ["### Node: computeLighting against the cube lookup", ""]
    if errors.get("client") or not cl or cl.get("error"):
        why = (cl or {}).get("error") or short((errors.get("client") or "no result").strip().splitlines()[-1], 200)
        lines += [f"Not measured: {why}", ""]
    else:
        lines += [
            f"`bench/lighting_bench.mjs` with `client/src/core.js` as it is, Node {cl['node']}, the uncompressed "
            f"sidecar. {cl['points']:,} points per set, the same sets as section 4: uniform in the world model's "
            "bounds, and the map's entity origins cycled and jittered ±16 units. Style values are the sidecar's "
            "defaults at time 0 (`sidecar.lightStyles` untouched). One pass checks the first 2,000 answers against "
            "Python's `compute_lighting` (local lights and candidate count exactly, the folded cube to float32 "
            "precision as `leafcube replay` compares it) and warms up; then `findLeaf`, `sampleAmbientCube` (the "
            "1.0 cube) and `computeLighting` (one `new LightingResult()` reused) run on the same points, the three "
            f"passes alternated with the order rotated, {cl['reps']} repetitions, median (min–max) in M calls/s. "
            "`lighting/cube` = computeLighting's rate over the cube's, within each repetition (median): 0.25 means "
            "a lighting call costs 4 cube lookups. `extra ns` = 1/lighting − 1/cube per call (medians). "
            "`candidates` = `LightingResult.candidates` per call, averaged over all points (lights that passed the "
            "sky and in-cube gates and have a score > 0); `listed` = the length of the leaf's cluster list the "
            "call walks (same points, from Python): the work grows with `listed`. `local + folded` = lights "
            "returned for the shader + lights folded into the cube, per call. Allocations per call are not "
            "measured (the existing client bench has no allocation check either).",
            "",
        ]
        rows_by_set: dict[str, list[list[str]]] = {"uniform": [], "entity": []}
        no_lights: dict[str, float] = {}
        ratios: dict[str, dict[str, float]] = {"uniform": {}, "entity": {}}
        for n in names:
            e = cl["maps"].get(n)
            if not e:
                continue
            if e.get("error"):
                rows_by_set["uniform"].append([label(n), counts(n), f"**error** {short(e['error'])}", *[""] * 7])
                continue
            for key, s in e.get("sets", {}).items():
                extra = 1e9 / s["lightingPerS"]["median"] - 1e9 / s["cubePerS"]["median"]
                if key == "uniform" and not li["maps"][n]["counts"].get("lights"):
                    no_lights[n] = extra
                ratios[key][n] = s["lightingOverCube"]["median"]
                rows_by_set[key].append(
                    [
                        label(n)
                        if key != "entity"
                        else f"{n} ({'sample map; ' if kinds[n] == 'sample' else ''}{s['origins']} origins)",
                        counts(n),
                        rate(s["findLeafPerS"], 1),
                        rate(s["cubePerS"], 2),
                        rate(s["lightingPerS"], 3),
                        f"{s['lightingOverCube']['median']:.3f}",
                        f"{extra:.0f}",
                        f"{s['candidatesPerCall']:.1f} / {s['listedPerCall']:.1f}",
                        f"{s['localPerCall']:.2f} + {s['foldedPerCall']:.1f}",
                        f"{s['lightMismatches']} / {s['cubeMismatches']} / {s['candidateMismatches']} "
                        f"of {s['checked']:,}",
                    ]
                )
        header = [
            "map",
            "K / C / M",
            "findLeaf (M/s)",
            "cube (M/s)",
            "computeLighting (M/s)",
            "lighting/cube",
            "extra ns",
            "candidates / listed",
            "local + folded",
            "mismatches lights / cube / candidates",
        ]
        shared_names = [n for n in names if kinds[n] == "shared"]
        summary = []
        for key, what in (("uniform", "uniform points"), ("entity", "entity origins")):
            vals = [ratios[key][n] for n in shared_names if n in ratios[key]]
            if vals:
                summary.append(
                    f"at {what} the median lighting/cube over the shared maps is {statistics.median(vals):.2f} "
                    f"(range {min(vals):.3f}–{max(vals):.2f})"
                )
        crack = cl["maps"].get("cs_crackhouse", {}).get("sets", {}).get("uniform")
        if crack:
            summary.append(
                f"cs_crackhouse ({counts('cs_crackhouse')}) lights {crack['lightingPerS']['median'] / 1e6:.2f}M "
                f"points/s against {crack['cubePerS']['median'] / 1e6:.2f}M cube lookups/s, with "
                f"{crack['candidatesPerCall']:.0f} candidates per call"
            )
        if no_lights:
            summary.append(
                "on the maps without lights (K = 0: "
                + ", ".join(f"{n} +{v:.0f} ns" for n, v in no_lights.items())
                + ") the extra is computeLighting's fixed work: it copies the cube into the result and clears "
                "its other arrays (`clearLighting`)"
            )
        lines += ["Uniform points:", "", *table(header, rows_by_set["uniform"]), ""]
        if rows_by_set["entity"]:
            lines += ["Entity origins (maps with entities):", "", *table(header, rows_by_set["entity"]), ""]
        if summary:
            lines += ["In short: " + "; ".join(summary) + ".", ""]

    # Python
    py = li.get("python")
    lines += ["### Python: compute_lighting, and the verifier's replay", ""]
    if errors.get("python") or not py:
        why = short((errors.get("python") or "no result").strip().splitlines()[-1], 200)
        lines += [f"Not measured: {why}", ""]
    else:
        first = next(iter(py.values()))
        lines += [
            f"On {first['points']:,} uniform points per map (the first of section 4's points), the four calls "
            "alternated within every repetition, median (min–max) in thousands of points per second: "
            "`leafcube.reference.lookup.lookup` (the 1.0 cube), "
            "`leafcube.reference.lighting.compute_lighting` (the vectorised reference: it runs `lookup` first, then "
            "groups the points by light list), and "
            "`leafcube.verify.replay.compare` on two traces of the same points made with `encode_trace` and read "
            "back with `parse_trace`: cube-only (trace 1.0 fields) and with lighting (trace 1.1: "
            "`TraceLighting` from compute_lighting's own answers, one style-value set), so every lookup matches "
            "and this is the full cost of a passing replay. With lighting, `compare` runs `lookup` and then "
            "`compute_lighting` (which looks up again). Not included: reading the trace file, identifying the sidecar.",
            "",
        ]
        body = []
        for n in names:
            v = py.get(n)
            if not v:
                continue

            def k(s: dict[str, float]) -> str:
                return f"{s['median'] / 1e3:.0f} ({s['min'] / 1e3:.0f}–{s['max'] / 1e3:.0f})"

            mism = v["mismatches"]
            body.append(
                [
                    label(n),
                    counts(n),
                    f"{v['candidates_per_point']:.1f} / {v['listed_per_point']:.1f}",
                    k(v["lookup_per_s"]),
                    k(v["lighting_per_s"]),
                    f"{v['lighting_over_lookup']['median']:.3f}",
                    k(v["compare_cube_per_s"]),
                    k(v["compare_lit_per_s"]),
                    f"{v['lit_over_cube_replay']['median']:.3f}",
                    f"{mism.get('cube', '–')} / {mism.get('lit', '–')}",
                    f"{kb(v['trace_bytes']['cube'])} / {kb(v['trace_bytes']['lit'])}",
                ]
            )
        lines += [
            *table(
                [
                    "map",
                    "K / C / M",
                    "candidates / listed",
                    "lookup (k/s)",
                    "compute_lighting (k/s)",
                    "lighting/lookup",
                    "replay cube-only (k/s)",
                    "replay with lighting (k/s)",
                    "with/without",
                    "mismatches (cube-only / lighting)",
                    "trace bytes (cube-only / lighting)",
                ],
                body,
            ),
            "",
        ]
        sh = [py[n] for n in names if n in py and kinds[n] == "shared"]
        if sh:
            lr = [v["lighting_over_lookup"]["median"] for v in sh]
            rr = [v["lit_over_cube_replay"]["median"] for v in sh]
            slowest = min(sh, key=lambda v: v["compare_lit_per_s"]["median"])
            slow_name = next(n for n in names if py.get(n) is slowest)
            lines += [
                f"In short: over the shared maps compute_lighting runs at {statistics.median(lr):.2f}× lookup's "
                f"rate (median; range {min(lr):.3f}–{max(lr):.2f}), and a replay with lighting at "
                f"{statistics.median(rr):.2f}× the cube-only replay's (range {min(rr):.3f}–{max(rr):.2f}); the "
                f"slowest is {slow_name} at {slowest['compare_lit_per_s']['median'] / 1e3:.0f}k lookups/s "
                f"({slowest['candidates_per_point']:.0f} candidates per point).",
                "",
            ]

    # size
    sz = li.get("size")
    lines += ["### Size: the five light arrays", ""]
    if errors.get("size") or not sz:
        why = short((errors.get("size") or "no result").strip().splitlines()[-1], 200)
        lines += [f"Not measured: {why}", ""]
    else:
        lines += [
            "Bytes of `leafVis`, `lightParams`, `lightInfo`, `clusterLights`, `visibleLights` as stored "
            "(uncompressed), and the sidecar buffer laid out (`layout_buffer`) with them and without them "
            '(`layout_buffer(arrays, "1.0")`: the same arrays as a 1.0 buffer), both compressed '
            f"with zstd level {r['zstd_level']} as `encode_sidecar` does. Growth = with − without; `of BSP` = "
            "the zstd growth as a share of the BSP file. The manifest (JSON, not compressed; in section 3) is "
            "not counted here. The sizes of section 3 already include these arrays.",
            "",
        ]
        body = []
        growth_pct = []
        for n in names:
            v = sz.get(n)
            if not v:
                continue
            a = v["arrays"]
            zg = v["zstd_with"] - v["zstd_without"]
            if kinds[n] == "shared":
                growth_pct.append(100 * zg / v["bsp"])
            body.append(
                [
                    label(n),
                    counts(n),
                    *[nbytes(a.get(k)) for k in ("leafVis", "lightParams", "lightInfo", "clusterLights")],
                    nbytes(a.get("visibleLights")),
                    nbytes(v["arrays_total"]),
                    f"{nbytes(v['raw_without'])} → {nbytes(v['raw_with'])}",
                    f"{nbytes(v['zstd_without'])} → {nbytes(v['zstd_with'])}",
                    f"+{nbytes(zg)} (+{100 * zg / v['zstd_without']:.0f}%)",
                    pct(zg, v["bsp"]),
                ]
            )
        lines += [
            *table(
                [
                    "map",
                    "K / C / M",
                    "leafVis",
                    "lightParams",
                    "lightInfo",
                    "clusterLights",
                    "visibleLights",
                    "five arrays",
                    "raw buffer without → with",
                    "zstd without → with",
                    "zstd growth",
                    "of BSP",
                ],
                body,
            ),
            "",
        ]
        if growth_pct:
            lines += [
                f"In short: on the shared maps the light arrays add a median {statistics.median(growth_pct):.2f}% "
                f"of the BSP to the zstd sidecar (range {min(growth_pct):.2f}–{max(growth_pct):.2f}%).",
                "",
            ]
    return lines


# `make consistency` (scripts/consistency.py --output bench/consistency.md) writes this file beside results.md; a
# bench run only links to it, so neither erases the other's numbers.
CONSISTENCY_FILE = "consistency.md"


def render_consistency(out_dir: Path) -> list[str]:
    """The consistency diagnostic's place in results.md: a link to its own file (not measured by `make bench`)."""
    lines = ["## Consistency: ambient cubes against the lightmaps", ""]
    where = f"[{CONSISTENCY_FILE}]({CONSISTENCY_FILE})"
    if (out_dir / CONSISTENCY_FILE).exists():
        lines.append(
            "Not part of `make bench`: `make consistency` (scripts/consistency.py) writes the rank correlation of each "
            f"ambient cube face with the lightmaps it faces, per shared map, and what was found, to {where}."
        )
    else:
        lines.append(f"Not part of `make bench`, and not run in this checkout: `make consistency` writes {where}.")
    return [*lines, ""]


def render_browser_entities(r: dict[str, Any]) -> list[str]:
    """Entities in headless Chromium (bench/browser_entities.mjs): a shared leafcube material vs a clone per entity."""
    be = r.get("browser_entities")
    if not be:
        return []
    lines = ["### Entities in headless Chromium: one shared material against a clone per entity", ""]
    if be.get("error") or not be.get("runs"):
        return [*lines, f"Not measured: {short(be.get('error') or 'no runs', 300)}.", ""]
    lines += [
        f"`bench/browser_entities.mjs` (page `client/test/browser/bench.page.js`), three r{be['three']}, software "
        "WebGL2: N spheres, each with its own ambient cube, drawn with ONE leafcube material shared by all (`shared`) "
        "or a material clone per entity (`clone`), for the patched MeshLambertMaterial (a std140 block per entity) and "
        "a ShaderMaterial with the leafcube chunks (plain uniforms). Both scenes of a pair are built first, then "
        f"measured alternately, {be['rounds']} rounds of {be['frames']} frames: medians (min). A frame is waited for "
        "with a 1-pixel readPixels; render() CPU is the JS time of `renderer.render`; the first frame includes "
        "compiling and uploads; JS heap: growth while building the scene (negative when a garbage collection ran "
        "meanwhile: no ratio then).",
        "",
    ]
    body = []
    for e in be["runs"]:
        body.append(
            [
                e["material"],
                f"{e['count']:,}",
                e["mode"],
                f"{e['frameMs']:.1f} ({e['frameMsMin']:.1f})",
                f"{e['renderCpuMs']:.1f} ({e['renderCpuMsMin']:.1f})",
                f"{e['firstFrameMs']:.0f}",
                e["programs"],
                f"{e['materials']:,}",
                f"{e['calls']:,}",
                f"{e['uniformBlocks']:,} ({nbytes(e['uniformBlockBytes'])})",
                f"{e['heapBytes'] / 1e6:.1f} MB",
                f"**{e['glError']}**" if e["glError"] else "0",
            ]
        )
    header = ["material", "entities", "mode", "frame (ms)", "render() CPU (ms)", "first frame (ms)", "programs"]
    header += ["materials", "draw calls", "uniform blocks (bytes)", "JS heap growth", "GL error"]
    lines += [*table(header, body), ""]
    # clone / shared of each (material, count) pair: what one shared material saves
    pairs = {(e["material"], e["count"], e["mode"]): e for e in be["runs"]}
    ratios = [
        f"{m} {n:,}: frame {ratio(c['frameMs'], s['frameMs'])}x, first frame "
        f"{ratio(c['firstFrameMs'], s['firstFrameMs'])}x, JS heap "
        + (f"{ratio(c['heapBytes'], s['heapBytes'])}x" if min(c["heapBytes"], s["heapBytes"]) > 0 else "–")
        for (m, n, mode), s in pairs.items()
        if mode == "shared" and (c := pairs.get((m, n, "clone")))
    ]
    if ratios:
        lines += ["Clone per entity / shared material: " + "; ".join(ratios) + ".", ""]
    return lines


FIRST_ANSWER_LABEL = {  # bench/first_answer/page.js's variants, in the order rendered
    "sidecar-fzstd": "zstd sidecar, fzstd (the default decoder)",
    "sidecar-dszstd": "zstd sidecar, DecompressionStream('zstd')",
    "sidecar-identity": "uncompressed sidecar, no Content-Encoding",
    "sidecar-gzip": "uncompressed sidecar, Content-Encoding: gzip (level 9)",
    "sidecar-br": "uncompressed sidecar, Content-Encoding: br (quality 11)",
    "sidecar-ce-zstd": "uncompressed sidecar, Content-Encoding: zstd (the sidecar's own frame)",
    "bsp-range": "BSP peer, range requests (header, lumps, the leaf's samples)",
    "bsp-whole": "BSP peer, the whole file",
    "mem-fzstd": "in memory: zstd sidecar (loader.parse, fzstd)",
    "mem-identity": "in memory: uncompressed sidecar (loader.parse)",
    "mem-bsp": "in memory: BSP peer",
    "sidecar-fzstd@head": "zstd sidecar, fzstd: the last commit's loader",
    "sidecar-identity@head": "uncompressed sidecar: the last commit's loader",
    "sidecar-br@head": "uncompressed sidecar, br: the last commit's loader",
}


def _fa_ms(s: dict[str, float] | None) -> str:
    """'median (min–max)' of a first_answer summary, already in milliseconds."""
    if not s:
        return "–"

    def f(v: float) -> str:
        return f"{v:.{3 if v < 1 else 2 if v < 10 else 1 if v < 100 else 0}f}"

    return f"{f(s['median'])} ({f(s['min'])}–{f(s['max'])})"


def first_answer_verdict(r: dict[str, Any]) -> tuple[str, str, str] | None:
    """(measured, verdict, why) of issue 16's browser row from `first_answer`, or None when it was not measured."""
    fa = r.get("first_answer")
    if not fa or fa.get("error") or not fa.get("variants"):
        return None
    v = fa["variants"]
    ok = {k: e for k, e in v.items() if "coldMs" in e}
    sidecars = [k for k in ok if k.startswith("sidecar-") and not k.endswith("@head")]
    peers = [k for k in ok if k.startswith("bsp-")]
    if not sidecars or not peers:
        return None

    def best(keys: list[str], when: str) -> str:
        return min(keys, key=lambda k: ok[k][when]["median"])

    parts, met = [], []
    for when in ("coldMs", "warmMs"):
        s, b = best(sidecars, when), best(peers, when)
        sm, bm = ok[s][when]["median"], ok[b][when]["median"]
        met.append(sm <= bm)
        parts.append(f"{when[:4]}: best sidecar {s} {sm:.1f} ms vs best peer {b} {bm:.1f} ms ({bm / sm:.1f}x)")
    if "sidecar-fzstd" in ok:
        fz, peer = ok["sidecar-fzstd"]["coldMs"]["median"], min(ok[k]["coldMs"]["median"] for k in peers)
        parts.append(f"the zstd sidecar with fzstd: cold {fz:.1f} ms ({'no slower' if fz <= peer else 'slower'})")
    mem = {k: ok[k] for k in ("mem-identity", "mem-fzstd", "mem-bsp") if k in ok}
    if len(mem) == 3:
        wc = [f"{mem[k]['warmMs']['median']:.2f} / {mem[k]['coldMs']['median']:.1f} ms" for k in mem]
        parts.append(
            f"bytes in memory to the answer (warm / cold): uncompressed sidecar {wc[0]}, zstd {wc[1]}, peer {wc[2]}"
        )
    sent = ("sidecar-br", "sidecar-fzstd", "bsp-range", "bsp-whole")
    byte_parts = [f"{k} {nbytes(ok[k]['coldBytes']['median'])}" for k in sent if k in ok]
    measured = "; ".join(parts) + "; bytes: " + ", ".join(byte_parts)
    verdict = (
        "met (from the first fetch), warm and cold"
        if all(met)
        else (
            "missed "
            + " and ".join(w for w, m in zip(("cold", "warm"), met, strict=True) if not m)
            + " (from the first fetch)"
        )
    )
    if len(mem) == 3:
        slow = [
            f"{w} {mem['mem-identity'][k]['median'] / mem['mem-bsp'][k]['median']:.1f}x"
            for w, k in (("warm", "warmMs"), ("cold", "coldMs"))
            if mem["mem-identity"][k]["median"] > mem["mem-bsp"][k]["median"]
        ]
        verdict += "; from bytes already in memory: " + (f"missed ({', '.join(slow)} slower)" if slow else "met")
    why = (
        "from the first fetch the peer pays three sequential round trips (header, lumps, the leaf's samples) or the "
        "whole 3.5 MB file; from bytes in memory it reads one leaf, while the sidecar's constructor (lookup.js) "
        "parses the layout and validates every index (colours are decoded per leaf on its first lookup), and "
        "fzstd's cold decode is the largest single cost of the zstd sidecar: serving the uncompressed buffer with "
        "Content-Encoding br or gzip decodes natively (section First answer in the browser)"
    )
    return measured, verdict, why


def render_first_answer(r: dict[str, Any]) -> list[str]:
    """Issue 16's browser row measured (bench/first_answer/run.mjs): fetch start to the first computeLighting answer."""
    fa = r.get("first_answer")
    if not fa:
        return []
    lines = ["### First answer in the browser: the sidecar against a lazy reader of the BSP's own lumps", ""]
    if fa.get("error") or not fa.get("variants"):
        return [*lines, f"Not measured: {short(fa.get('error') or 'no variants', 300)}.", ""]
    sz = fa["sizes"]
    lines += [
        f"`bench/first_answer/run.mjs` in headless Chromium {fa['browser']} (`/usr/bin/chromium`, pages from "
        f"127.0.0.1, cross-origin isolated: {fa['crossOriginIsolated']}, so the timer steps by 5 us), map {fa['map']} "
        f"({kb(sz['bsp'])}), point {' '.join(str(c) for c in fa['point'])} (info_player_start at eye height). Time "
        "from the first fetch to the first `computeLighting` answer. Cold: a new browser context per run (empty HTTP "
        f"cache, page modules loaded before the clock starts), {fa['reps']['cold']} runs; warm: one page, each variant "
        f"run once to fill the cache, then {fa['reps']['warm']} runs (an HTTP-cache hit, JIT-warm code, nothing kept "
        "in JS). The variants alternate within every repetition, side by side in one run on this shared 2-core machine "
        "(its load moves every figure; compare within the table). Bytes: the response bodies the server sent in a cold "
        f"run. `Accept-Encoding` sent by Chromium: {', '.join(fa.get('acceptEncoding') or ['–'])}. "
        f"DecompressionStream('zstd'): {'supported' if fa.get('decompressionStreamZstd') else 'not supported'}. "
        f"Sizes: manifest {nbytes(sz['manifest'])} (gzip {nbytes(sz['gzip']['manifest'])}, br "
        f"{nbytes(sz['br']['manifest'])}), arrays.bin {kb(sz['arrays'])} (zstd-19 {kb(sz['arraysZst'])}, gzip "
        f"{kb(sz['gzip']['arrays'])}, br {kb(sz['br']['arrays'])}).",
        "",
    ]
    body = []
    for key, label in FIRST_ANSWER_LABEL.items():
        e = fa["variants"].get(key)
        if e is None:
            continue
        if "unsupported" in e:
            body.append([label, "–", "–", f"not measured: {e['unsupported']}"])
            continue
        body.append([label, nbytes(e["coldBytes"]["median"]), _fa_ms(e["coldMs"]), _fa_ms(e["warmMs"])])
    lines += [*table(["how", "bytes (cold)", "cold (ms)", "warm (ms)"], body), ""]
    check = fa.get("peerCheck") or {}
    lines += [
        "Same answer: every variant's LightingResult (every field, bit for bit) equals the uncompressed sidecar's"
        + (f" except {', '.join(fa['mismatched'])}" if fa.get("mismatched") else "")
        + f"; the peer (whole file) against the sidecar at {check.get('points', 0):,} points: "
        f"{check.get('mismatches', '–')} differ. The in-memory rows start from bytes already fetched (their bytes are "
        "what was fetched before the clock started). Over 127.0.0.1 bytes cost almost nothing, so the uncompressed "
        "buffer with no Content-Encoding is the quickest here; over a real link every 100 kB is about 8 ms at 100 "
        "Mbit/s, and br / gzip send 3.5x / 2.9x fewer bytes than it for a native decode.",
        "",
    ]
    verdict = first_answer_verdict(r)
    if verdict:
        lines += [f"Verdict: {verdict[1]}. {verdict[0]}.", ""]
    return lines


def render(r: dict[str, Any], out_dir: Path) -> None:
    lines: list[str] = []
    mach = r["machine"]
    maps = r["maps"]
    shared = [m for m in maps if m["kind"] == "shared"]
    ip = r.get("inprocess", {})
    v = mach["versions"]
    lines += [
        "# leafcube benchmarks",
        "",
        f"Made by `make bench` (`bench/run.py`) on {mach['date']}, leafcube commit `{mach['leafcube_commit']}`"
        + (" with uncommitted changes in pipeline/" if mach.get("pipeline_modified") else "")
        + (" (**--quick** run: fewer repetitions)" if r.get("quick") else "")
        + f"; the whole run took "
        f"{r['elapsed_s'].get('total', 0):.0f} s. Every number is in `bench/results.json`.",
        "",
        f"Machine: {mach['cpu']}, {mach['nproc']} CPUs (`nproc`), {mach['memory']} RAM, Linux {mach['kernel']}; "
        f"Python {mach['python']}, numpy {v.get('numpy')}, zstandard {v.get('zstandard')}, Node {mach['node']}. "
        f"Peers: srctools {v.get('srctools')}, bsp_tool {v.get('bsp_tool')}, valvebsp {v.get('valvebsp')}, "
        f"sourcepp {v.get('sourcepp')} (PyPI wheels, installed by the `bench` extra). Load average (1, 5, 15 min) "
        f"at the start {mach.get('loadavg_start')}, at the end {mach.get('loadavg_end')} (the run itself keeps "
        "about one of the CPUs busy)."
        + (f" Environment: {', '.join(f'{k}={v}' for k, v in mach['env'].items())}" if mach.get("env") else "")
        + (
            " (Python writes no bytecode cache itself; `bench/run.py` compiles pipeline/ once before any timing, as "
            "an install would, so no timed process compiles the package)."
            if mach.get("env", {}).get("PYTHONDONTWRITEBYTECODE")
            else ""
        ),
        "",
        "Method: times are medians with (min–max) over repetitions: 7 for anything under 0.5 s, 3 under 2.5 s, "
        "else 1 (the check run); the first call of every tool on every map is a discarded warm-up that also "
        "checks the tool's data against leafcube's. Each tool runs in a worker process of its own (imports done "
        "before timing), and the tools are alternated within every repetition. Files are in the page cache "
        "(warm reads). In-process times exclude start-up; whole-process times include it. zstd level "
        f"{r['zstd_level']} (leafcube's default) everywhere.",
        "",
    ]
    rows, facts = goals(r)
    lines += ["## Goals", ""]
    lines += table(["goal", "target", "measured", "verdict", "why"], rows)
    lines += [""]
    from bench import round2  # issue 16's goals, from the same run

    lines += round2.render_rows(r)

    # maps
    lines += [
        "## Maps",
        "",
        "Every PC map in `shared/maps` (not `edge/`) and the generated ones (`bench/maps.py`, "
        "made with `leafcube.testing.testmap.build_map`, cached in `bench/.cache/`).",
        "",
    ]
    lines += table(
        [
            "map",
            "kind",
            "BSP",
            "lump order",
            "ambient layout",
            "flavour",
            "size",
            "planes (lump)",
            "nodes",
            "leafs",
            "samples",
        ],
        [
            [
                m["name"],
                m["kind"] + (f": {m['note']}" if m["note"] else ""),
                f"v{m['bsp_version']}",
                m["lump_order"] + (f", {m['lzma_lumps']} LZMA lumps" if m["lzma_lumps"] else ""),
                m["layout"] or "none",
                m["flavour"] or "unlit",
                kb(m["size"]),
                m["plane_lump"],
                m["nodes"],
                m["leafs"],
                m["samples"],
            ]
            for m in maps
        ],
    )
    lines += [""]

    # in-process
    if ip:
        lines += [
            "## 1. Build in-process (ms)",
            "",
            "leafcube = `read_world` + `flatten` + `encode_sidecar` (uncompressed), as `build_in_memory` does; "
            "it includes the sha256 of the whole BSP the manifest records. Floor = open, read the 1036-byte "
            "header, seek+read each needed lump (planes, nodes, leafs, models, the chosen ambient lumps; LZMA "
            "lumps decoded). Peers = the library's own API up to numpy arrays of the same data "
            "(`bench/tools.py` says which calls), checked against leafcube's data on every map.",
            "",
        ]
        hdr = ["map", "leafcube build", "floor", *[PEER_LABEL[p] for p in PEERS]]
        body = []
        for m in maps:
            e = ip.get(m["name"])
            if not e:
                continue
            body.append(
                [
                    m["name"],
                    ms(e["leafcube"].get("build")),
                    ms(e["floor"].get("read")),
                    *[peer_cell(e.get(p)) for p in PEERS],
                ]
            )
        lines += [*table(hdr, body), ""]
        lines += ["Ratios leafcube/peer (time; below 1 = leafcube faster; only where the peer read the map right):", ""]
        body = []
        for m in maps:
            e = ip.get(m["name"])
            if not e:
                continue
            lc = med(e["leafcube"].get("build"))
            body.append(
                [
                    m["name"],
                    ratio(lc, med(e["floor"].get("read")), 1),
                    *[ratio(lc, med(e[p].get("seconds")), 3) if peer_ok(e.get(p)) else "–" for p in PEERS],
                ]
            )
        lines += [*table(["map", "leafcube/floor", *[PEER_LABEL[p] for p in PEERS]], body), ""]
        lines += [
            "leafcube's parts (ms) and what it reads. `read` includes the sha256 of the whole file; `sha256` is "
            "that hash timed alone (`file_sha256`, 1 MiB blocks); `compress` is zstd of the buffer (encode with "
            "zstd minus encode without); `floor zstd` is the same zstandard call on the same bytes; "
            "`hashlib.file_digest` is the fastest sha256 of the file in Python. Bytes read = header + needed "
            "lumps (`World.bytes_read`); the hash streams the whole file once more on top.",
            "",
        ]
        body = []
        for m in maps:
            e = ip.get(m["name"])
            if not e:
                continue
            lc = e["leafcube"]
            body.append(
                [
                    m["name"],
                    ms(lc.get("read")),
                    ms(lc.get("sha256")),
                    ms(e["sha256"].get("sha256")),
                    ms(lc.get("flatten")),
                    ms(lc.get("encode")),
                    ms(lc.get("compress")),
                    ms(e["floor_zstd"].get("compress")),
                    f"{kb(lc.get('bytes_read'))} of {kb(m['size'])} ({pct(lc.get('bytes_read') or 0, m['size'])})",
                ]
            )
        lines += [
            *table(
                [
                    "map",
                    "read",
                    "sha256 (leafcube)",
                    "sha256 (file_digest)",
                    "flatten",
                    "encode",
                    f"compress (zstd-{r['zstd_level']})",
                    "floor zstd",
                    "lump bytes read",
                ],
                body,
            ),
            "",
        ]
        big = next((m for m in maps if m["name"].startswith("big_")), None)
        if big and big["name"] in ip:
            e = ip[big["name"]]
            lc = e["leafcube"]
            lines += [
                f"### The {kb(big['size'])} file ({big['note']})",
                "",
                f"leafcube reads {lc.get('bytes_read'):,.0f} bytes of lumps = "
                f"{pct(lc.get('bytes_read') or 0, big['size'])} of the file; its build takes {ms(lc.get('build'))} ms, "
                f"of which the sha256 of the whole file (required by the manifest's `source.sha256`) is "
                f"{ms(lc.get('sha256'))} ms; without it the build is "
                f"{(med(lc.get('build')) - med(lc.get('sha256'))) * 1e3:.1f} ms. Bytes each tool's call read "
                "through read() system calls (`rchar` of /proc/self/io; memory-mapped reads do not show):",
                "",
            ]
            body = [
                [
                    "leafcube `read_world` (the lumps + the sha256 pass over the file)",
                    f"{int(e['leafcube'].get('rchar') or 0):,}",
                    pct(e["leafcube"].get("rchar") or 0, big["size"]),
                ],
                ["floor", f"{e['floor'].get('rchar') or 0:,}", pct(e["floor"].get("rchar") or 0, big["size"])],
            ]
            for p in PEERS:
                pe = e.get(p) or {}
                body.append(
                    [
                        PEER_LABEL[p],
                        f"{pe.get('rchar'):,}" if pe.get("rchar") is not None else pe.get("status"),
                        pct(pe.get("rchar") or 0, big["size"]) if pe.get("rchar") is not None else "",
                    ]
                )
            lines += [*table(["tool", "bytes read", "of the file"], body), ""]
        # failures
        fails = []
        for m in maps:
            e = ip.get(m["name"], {})
            for p in PEERS:
                pe = e.get(p)
                if pe and pe["status"] != "ok":
                    fails.append(
                        [
                            PEER_LABEL[p],
                            m["name"],
                            pe["status"],
                            short(pe.get("error") or "; ".join(pe.get("diff", [])), 160),
                        ]
                    )
        if ip.get("_import_errors"):
            for t, err in ip["_import_errors"].items():
                fails.append([t, "all", "not installed / import fails", short(err, 160)])
        lines += ["### Where a peer fails or misreads", ""]
        lines += (table(["peer", "map", "status", "detail"], fails) if fails else ["none"]) + [""]

    # whole process
    pr = r.get("process")
    if pr:
        lines += [
            "## 2. Whole process (ms, subprocess wall time)",
            "",
            "`leafcube build MAP -o DIR -q` (and with `--compress zstd`) from the venv's console script, "
            "start-up and imports included; maps alternated within each repetition.",
            "",
        ]
        body = [
            [m["name"], ms(pr["maps"][m["name"]]["none"], 0), ms(pr["maps"][m["name"]]["zstd"], 0)]
            for m in maps
            if m["name"] in pr["maps"]
        ]
        lines += [*table(["map", "build", "build --compress zstd"], body), ""]
        body = [[k, ms(s, 0)] for k, s in pr["baseline"].items()]
        b = pr["batch"]
        body.append(
            [
                f"`leafcube build` of all {b['maps']} shared maps ({kb(b['bytes'])}) in one process",
                ms(b["subprocess"], 0),
            ]
        )
        body.append([f"the same {b['maps']} maps with `build_in_memory` in a warm process", ms(b["in_process"], 1)])
        lines += [*table(["for comparison", "ms"], body), ""]

    # size
    size = r.get("size")
    if size:
        lines += [
            "## 3. Size",
            "",
            f"Sidecar buffer (`arrays.bin`) raw and zstd-{r['zstd_level']} (`arrays.bin.zst`); the manifest is "
            "listed apart, as is and zstd at the same level (the size goal counts both). Source lumps"
            " = the lumps the sidecar derives from (planes, nodes, leafs, models, "
            "the chosen ambient lumps), decompressed, concatenated, and zstd at the same level.",
            "",
        ]
        body = []
        for m in maps:
            s = size.get(m["name"])
            if not s:
                continue
            body.append(
                [
                    m["name"],
                    kb(s["bsp"]),
                    kb(s["sidecar_raw"]),
                    kb(s["sidecar_zstd"]),
                    pct(s["sidecar_zstd"], s["bsp"]),
                    f"{s['manifest']:,} B",
                    f"{s['manifest_zstd']:,} B" if "manifest_zstd" in s else "–",
                    pct(s["sidecar_zstd"] + s["manifest_zstd"], s["bsp"]) if "manifest_zstd" in s else "–",
                    kb(s["source_lumps_raw"]),
                    kb(s["source_lumps_zstd"]),
                    ratio(s["sidecar_raw"], s["source_lumps_raw"]),
                    ratio(s["sidecar_zstd"], s["source_lumps_zstd"]),
                ]
            )
        sh = [size[m["name"]] for m in shared if m["name"] in size]
        if sh:
            body.append(
                [
                    "**median (shared maps)**",
                    kb(medianof([s["bsp"] for s in sh])),
                    kb(medianof([s["sidecar_raw"] for s in sh])),
                    kb(medianof([s["sidecar_zstd"] for s in sh])),
                    f"{100 * medianof([s['sidecar_zstd'] / s['bsp'] for s in sh]):.2f}%",
                    "",
                    "",
                    f"{100 * medianof([(s['sidecar_zstd'] + s.get('manifest_zstd', 0)) / s['bsp'] for s in sh]):.2f}%",
                    "",
                    "",
                    f"{medianof([s['sidecar_raw'] / s['source_lumps_raw'] for s in sh]):.2f}",
                    f"{medianof([s['sidecar_zstd'] / s['source_lumps_zstd'] for s in sh]):.2f}",
                ]
            )
        lines += [
            *table(
                [
                    "map",
                    "BSP",
                    "sidecar raw",
                    "sidecar zstd",
                    "zstd / BSP",
                    "manifest",
                    "manifest zstd",
                    "(zstd + manifest zstd) / BSP",
                    "source lumps raw",
                    "source lumps zstd",
                    "raw/lumps",
                    "zstd/lumps zstd",
                ],
                body,
            ),
            "",
        ]

    # client
    cl = r.get("client")
    if cl:
        lines += ["## 4. Client (Node)", ""]
        if cl.get("error"):
            lines += [f"Not measured: {cl['error']}", ""]
        else:
            lines += [
                f"`bench/client_bench.mjs` with `client/src/core.js` as it is, Node {cl['node']}. Load = "
                "`parseSidecar(manifestText, bytes)` on bytes already in memory (manifest JSON, checks, index "
                "validation, views; zstd decode with fzstd for `.zst`). Lookups: "
                f"{cl['points']:,} points uniform in the world model's bounds, one warm-up pass (which also checks "
                "every leaf and the first 2,000 cubes bit for bit against leafcube's Python lookup), then "
                "findLeaf and full-cube passes alternated. `lit / samples` = share of points whose leaf has "
                "ambient light / mean samples averaged per lit lookup. The `entities` columns repeat the "
                "lookups at the map's entity origins (cycled to the same count, jittered ±16 units): where a "
                "client actually looks things up.",
                "",
            ]
            body = []
            for m in maps:
                e = cl["maps"].get(m["name"])
                if not e:
                    continue
                if e.get("error"):
                    body.append([m["name"], f"**error** {short(e['error'])}", *[""] * 8])
                    continue
                ent = e.get("entity")
                body.append(
                    [
                        m["name"],
                        ms(per_call(e["loadRawMs"])),
                        ms(per_call(e["loadZstdMs"])),
                        rate(e["findLeafPerS"], 1),
                        rate(e["cubePerS"], 2),
                        f"{100 * e['lit_fraction']:.0f}% / {e['samples_per_lit_lookup']:.1f}",
                        f"{e['leafMismatches']} / {e['cubeMismatches']}",
                        rate(ent["findLeafPerS"], 1) if ent else "no entities",
                        rate(ent["cubePerS"], 2) if ent else "",
                        f"{ent['origins']}: {100 * ent['lit_fraction']:.0f}% / {ent['samples_per_lit_lookup']:.1f}"
                        f" ({ent['leafMismatches']} / {ent['cubeMismatches']})"
                        if ent
                        else "",
                    ]
                )
            lines += [
                *table(
                    [
                        "map",
                        "load raw (ms)",
                        "load zstd (ms)",
                        "findLeaf (M/s)",
                        "full cube (M/s)",
                        "lit / samples",
                        "mismatches leaf / cube",
                        "entities: findLeaf (M/s)",
                        "entities: full cube (M/s)",
                        "origins: lit / samples (mismatches)",
                    ],
                    body,
                ),
                "",
            ]
    br = r.get("browser")
    if br:
        lines += ["### The same in headless Chromium", ""]
        if br.get("skipped") or br.get("error") or not br.get("maps"):
            lines += [f"Not measured: {br.get('skipped') or br.get('error') or 'no maps'}.", ""]
        else:
            lines += [
                f"{br['version']} (`--headless=new`, installed on this machine, not downloaded), page "
                "`bench/browser_bench.html` served from 127.0.0.1, the same loops (`bench/lookup_loops.mjs`) "
                f"and {br['points']:,} points. Load = parseSidecar on bytes already fetched.",
                "",
            ]
            body = []
            for name, e in br["maps"].items():
                if e.get("error"):
                    body.append([name, f"**error** {short(e['error'])}", "", "", "", ""])
                    continue
                node = ((cl or {}).get("maps") or {}).get(name, {})
                body.append(
                    [
                        name,
                        ms(per_call(e["loadRawMs"])),
                        ms(per_call(e["loadZstdMs"])),
                        rate(e["findLeafPerS"], 1),
                        rate(e["cubePerS"], 2),
                        f"{e['leafMismatches']} / {e['cubeMismatches']}",
                        f"{e['findLeafPerS']['median'] / node['findLeafPerS']['median']:.2f} / "
                        f"{e['cubePerS']['median'] / node['cubePerS']['median']:.2f}"
                        if node.get("cubePerS")
                        else "–",
                    ]
                )
            lines += [
                *table(
                    [
                        "map",
                        "load raw (ms)",
                        "load zstd (ms)",
                        "findLeaf (M/s)",
                        "full cube (M/s)",
                        "leaf / cube mismatches",
                        "Chromium/Node rate",
                    ],
                    body,
                ),
                "",
            ]

    lines += render_browser_entities(r)
    lines += render_first_answer(r)

    # replay
    rp = r.get("replay")
    if rp:
        lines += [
            "## 5. Verifier (replay)",
            "",
            "`leafcube.verify.replay.compare(arrays, trace)` on a synthetic trace of uniform points whose "
            "recorded answers are leafcube's own (so every lookup matches: the full cost of a passing replay). "
            "`lookup()` is the numpy lookup compare runs inside; the rest is the comparison. Not included: "
            "reading the trace file and identifying the sidecar (one build of its flavour, by content; once per "
            "replay).",
            "",
        ]
        body = [
            [
                n,
                f"{v['points']:,}",
                ms(v["compare_s"], 0),
                ms(v["lookup_s"], 0),
                f"{v['per_s']['median'] / 1e6:.2f} ({v['per_s']['min'] / 1e6:.2f}–{v['per_s']['max'] / 1e6:.2f})",
                v["mismatches"],
            ]
            for n, v in rp.items()
        ]
        lines += [
            *table(["map", "lookups", "compare (ms)", "of which lookup() (ms)", "lookups/s (M)", "mismatches"], body),
            "",
        ]
        for n, v in rp.items():
            c = v.get("cli")
            if c:
                ok = all(code == 0 for code in c["exit_codes"])
                lines += [
                    f"The whole command, `leafcube replay {n}.bsp TRACE` in a fresh process (a {kb(c['trace_bytes'])} "
                    f"msgpack trace of {v['points']:,} lookups; start-up, identifying the sidecar, reading the trace "
                    f"and `compare` included): {ms(c['seconds'], 0)} ms, {c['per_s']['median'] / 1e6:.2f}M lookups/s"
                    + ("" if ok else f" (**exit codes {c['exit_codes']}**, 0 expected)")
                    + (
                        f". With lookup()'s chunk halved ({c['chunk']} -> {c['chunk'] // 2}, patched into that "
                        f"process only; section 7): {ms(c['seconds_half_chunk'], 0)} ms"
                        if c.get("seconds_half_chunk")
                        else ""
                    )
                    + ".",
                    "",
                ]

    # scaling
    sc = [m for m in maps if m["name"] in r.get("scaling_maps", [])]
    if sc:
        lines += [
            "## 6. Scaling",
            "",
            "The generated kd-tree series (same recipe, growing size; the last one at "
            "the format's 16-bit limits). Build times in ms (median), lookup rates in M/s. ![scaling](scaling.png)",
            "",
        ]
        body = []
        for m in sc:
            e = ip.get(m["name"], {})
            c = (cl or {}).get("maps", {}).get(m["name"], {}) if cl else {}
            rep = (rp or {}).get(m["name"], {})

            def t(tool: str, key: str = "seconds", e: dict[str, Any] = e) -> str:
                pe = e.get(tool)
                if not pe or pe["status"] == "fails":
                    return "fails"
                val = med(pe.get(key))
                if val is None:
                    return "–"
                return f"{val * 1e3:.1f}" + ("*" if pe["status"] == "misreads" else "")

            body.append(
                [
                    m["name"],
                    m["nodes"],
                    m["plane_lump"],
                    m["leafs"],
                    m["samples"],
                    t("leafcube", "build"),
                    t("floor", "read"),
                    t("srctools"),
                    t("bsp_tool"),
                    t("valvebsp"),
                    t("sourcepp"),
                    t("sourcepp_raw"),
                    f"{c['findLeafPerS']['median'] / 1e6:.1f}" if c.get("findLeafPerS") else "–",
                    f"{c['cubePerS']['median'] / 1e6:.2f}" if c.get("cubePerS") else "–",
                    f"{rep['per_s']['median'] / 1e6:.2f}" if rep.get("per_s") else "–",
                ]
            )
        lines += table(
            [
                "map",
                "nodes",
                "planes (lump)",
                "leafs",
                "samples",
                "leafcube",
                "floor",
                "srctools",
                "bsp_tool",
                "valvebsp",
                "sourcepp",
                "sourcepp raw",
                "Node findLeaf",
                "Node cube",
                "replay",
            ],
            body,
        )
        lines += ["", "\\* wrong data (see above): timed, but not a valid result.", ""]
        plot(r, out_dir / "scaling.png")

    sp = r.get("speedups")
    if sp:
        lines += [
            "## 7. Candidate speed-ups in pipeline/ (measured here, not applied)",
            "",
            "`bench/speedups.py`: drop-in rewrites that give identical results (checked with `np.array_equal`, "
            "floats compared bit for bit), timed alternately against the pipeline's current code (median); the "
            "`CHUNK` rows time the first `lookup()` of fresh processes (what one `leafcube replay` does).",
            "",
        ]
        body = [
            [
                s["case"],
                s["map"],
                f"{s['original_s'] * 1e3:.2f}",
                f"{s['candidate_s'] * 1e3:.2f}",
                f"saves {(s['original_s'] - s['candidate_s']) * 1e3:.2f} ms"
                if "sha256" in s["case"]
                else f"{s['original_s'] / s['candidate_s']:.1f}×",
                "yes" if s["equal"] else "**NO**",
            ]
            for s in sp
        ]
        lines += [*table(["function", "map", "original (ms)", "candidate (ms)", "gain", "same result"], body), ""]

    lines += render_lighting(r)
    lines += render_consistency(out_dir)

    lines += ["## What was not measured", ""]
    notes = [
        "Cold-cache reads: every file is in the page cache (dropping caches needs privileges a benchmark "
        "should not use); on a cold disk the floor and leafcube both pay for the lumps they read, and leafcube "
        "also for the sha256 pass over the whole file.",
        "Peers' start-up: library import time is excluded from the in-process numbers.",
        "Edge maps (`shared/maps/edge/`: Xbox 360 and Strata v25) are outside this benchmark.",
        "Peers with a game hint: bsp_tool and valvebsp ran as a user would first run them, with autodetection "
        "(bsp_tool's `load_bsp`, valvebsp's default profile); `force_branch=left4dead2` or `profile='L4D2'` might "
        "read the L4D2 maps they fail on, and is not measured. Their wrong ambient data on v19 inline cubes "
        "(bsp_tool's field order), old per-leaf cubes (valvebsp reads 28-byte samples) and >32767 "
        "samples (bsp_tool's signed `first_sample`) are what their current versions return.",
        "Peers' full APIs: srctools and bsp_tool are timed up to the arrays leafcube needs, not what else they "
        "parse on demand; sourcepp's Python binding has no leaf or ambient parser, so those lumps come from "
        "its raw-lump call and numpy.",
    ]
    if r.get("lighting"):
        notes.append(
            "World lighting: not timed in headless Chromium; no count of allocations per `computeLighting` call; "
            "style values at time 0 only (a style whose value is 0 removes its lights from the candidates, so "
            "other moments may differ); the Python rows at uniform points only."
        )
    br = r.get("browser") or {}
    if br.get("skipped") or br.get("error"):
        notes.append(f"Headless Chromium: {br.get('skipped') or br.get('error')}.")
    for part, err in (r.get("lighting") or {}).get("errors", {}).items():
        notes.append(
            f"World lighting, part `{part}` failed: `{short(err.strip().splitlines()[-1], 200)}` "
            "(traceback in results.json)."
        )
    for sec, err in r.get("errors", {}).items():
        notes.append(
            f"Section `{sec}` failed: `{short(err.strip().splitlines()[-1], 200)}` (traceback in results.json)."
        )
    lines += [f"- {n}" for n in notes] + [""]
    (out_dir / "results.md").write_text("\n".join(lines))
    _ = facts


def plot(r: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    maps = [m for m in r["maps"] if m["name"] in r.get("scaling_maps", [])]
    ip = r.get("inprocess", {})
    cl = (r.get("client") or {}).get("maps", {})
    rp = r.get("replay") or {}
    nodes = [m["nodes"] for m in maps]
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.8))
    series = [("leafcube", "build", "leafcube build"), ("floor", "read", "floor (seek+read)")]
    series += [(p, "seconds", PEER_LABEL[p]) for p in PEERS]
    for i, (tool, key, label) in enumerate(series):
        ok, wrong = [], []
        for m, n in zip(maps, nodes, strict=True):
            pe = ip.get(m["name"], {}).get(tool)
            if pe and pe["status"] != "fails" and pe.get(key):
                (ok if pe["status"] == "ok" else wrong).append((n, pe[key]["median"] * 1e3))
        color = f"C{i}"
        if ok:
            a.plot(
                *zip(*ok, strict=True),
                marker="o",
                color=color,
                label=label,
                linewidth=2.5 if tool == "leafcube" else 1.2,
            )
        if wrong:
            a.scatter(
                *zip(*wrong, strict=True), marker="x", color=color, s=40, label=f"{label}: wrong data (timed anyway)"
            )
    shared = [m for m in r["maps"] if m["kind"] == "shared" and m["name"] in ip]
    shared = [m for m in shared if ip[m["name"]]["leafcube"].get("build")]
    a.scatter(
        [m["nodes"] for m in shared],
        [ip[m["name"]]["leafcube"]["build"]["median"] * 1e3 for m in shared],
        color="gray",
        s=14,
        label="leafcube, shared maps",
        zorder=3,
    )
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel("nodes")
    a.set_ylabel("in-process build / extraction (ms, median)")
    a.set_title("Build time vs map size (generated kd-tree series)")
    a.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=7)
    for key, label in (("findLeafPerS", "Node findLeaf"), ("cubePerS", "Node full cube")):
        xs = [m["nodes"] for m in maps if cl.get(m["name"], {}).get(key)]
        ys = [cl[m["name"]][key]["median"] / 1e6 for m in maps if cl.get(m["name"], {}).get(key)]
        if xs:
            b.plot(xs, ys, marker="o", label=label)
    xs = [m["nodes"] for m in maps if rp.get(m["name"], {}).get("per_s")]
    ys = [rp[m["name"]]["per_s"]["median"] / 1e6 for m in maps if rp.get(m["name"], {}).get("per_s")]
    if xs:
        b.plot(xs, ys, marker="s", label="Python replay (compare)")
    b.axhline(5, color="C0", linestyle=":", linewidth=1)
    b.axhline(2, color="C1", linestyle=":", linewidth=1)
    b.axhline(1, color="C2", linestyle=":", linewidth=1)
    b.set_xscale("log")
    b.set_xlabel("nodes")
    b.set_ylabel("lookups per second (millions, median)")
    b.set_title("Lookup rate vs map size (dotted: goals)")
    b.grid(True, which="both", alpha=0.3)
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
