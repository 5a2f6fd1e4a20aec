#!/usr/bin/env python3
"""Headless-browser check of the run explorer (issue 37 item 5), in the style of
check_report.py (whose Chromium helpers it uses).

Makes a smoke run (resource sharing, SC: traces kept at generations 0 and 2, so generation
1's paths are re-simulated) and its explorer (or takes --page INDEX.HTML with --run
RUN_DIR), then fails unless:
  - the page opens with no console message and no network request, and its screenshot
    has many colours (check_report's checks, but for its share of white);
  - driven by a script appended to a copy of the page (DOM events only: the slider's
    `input`, a point's `click` and `mousemove`), read back with --dump-dom:
      the slider changes the map (the drawn points and the generation shown);
      a click on a point draws its robots' paths (SVG polylines), "Recorded" for a
      generation with kept traces and "Re-simulated" for one without;
      hovering a point shows its genome id and fitness;
      the variance label of each generation says the share NumPy computes from the
      run's distances.parquet ((l1 + l2) / sum of the positive eigenvalues of the
      double-centred squared distances);
  - and the same checks fail on a copy whose slider is disconnected (a negative control).

Needs numpy and pyarrow (run it with the venv's Python). Usage:
  python tests/browser/check_explore.py [--bin PATH] [--keep DIR]
"""

import argparse
import html
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

sys.path.insert(0, str(Path(__file__).resolve().parent))
import check_report  # noqa: E402

ROOT = check_report.ROOT

DRIVER = """
<script>
window.addEventListener("load", () => setTimeout(() => {
  const out = {}, $ = (id) => document.getElementById(id);
  const map = () => $("map-0");
  const pts = () => [...map().querySelectorAll(".pt")].map(e =>
    (e.getAttribute("cx") || e.getAttribute("x")) + "," + (e.getAttribute("cy") || e.getAttribute("y"))).join(";");
  const slide = (v) => { const s = $("gen"); s.value = v; s.dispatchEvent(new Event("input")); };
  const click = (e) => e.dispatchEvent(new MouseEvent("click", { bubbles: true }));
  out.variance = {};
  out.first = map().dataset.generation;
  const before = pts();
  for (let i = +$("gen").max; i >= 0; i--) { slide(i); out.variance[map().dataset.generation] = $("variance-0").textContent; }
  out.second = map().dataset.generation;
  out.changed = pts() !== before;
  const p = map().querySelector(".pt.pop:not(.nopath)");
  if (p) {
    click(p);
    out.polylines = document.querySelectorAll("#traj svg polyline").length;
    out.robots = document.querySelectorAll("#traj svg .robot, #traj svg .death").length;
    out.source = $("detail-source").textContent;
    p.dispatchEvent(new MouseEvent("mousemove", { bubbles: true, clientX: 20, clientY: 20 }));
    out.tip = $("tip").textContent;
    out.tipShown = $("tip").style.display;
  }
  slide(1);
  const q = map().querySelector(".pt.pop:not(.nopath)");
  if (q) { click(q); out.source1 = $("detail-source").textContent; out.polylines1 = document.querySelectorAll("#traj svg polyline").length; }
  const pre = document.createElement("pre");
  pre.id = "check-result";
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
}, 50));
</script>
"""


def drive(page: Path, work: Path):
    """Opens a copy of `page` with the driver appended; returns (results, console lines)."""
    copy = page.parent / (page.stem + "-driven.html")
    copy.write_text(page.read_text().replace("</body>", DRIVER + "</body>"))
    profile = Path(tempfile.mkdtemp(prefix="profile-", dir=work))
    cmd = [check_report.chromium_binary(), *check_report.CHROMIUM_FLAGS, f"--user-data-dir={profile}",
           "--virtual-time-budget=5000", "--dump-dom", copy.resolve().as_uri()]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    console = [line for line in r.stderr.splitlines() if ":CONSOLE" in line or "Uncaught" in line]
    m = re.search(r'<pre id="check-result">(.*?)</pre>', r.stdout, re.S)
    return (json.loads(html.unescape(m.group(1))) if m else None), console


def shares(run: Path):
    """The variance share of every generation, from NumPy."""
    out = {}
    for gd in sorted(run.glob("gen-[0-9][0-9][0-9][0-9]")):
        path = gd / "distances.parquet"
        t = pq.read_table(path)
        meta = json.loads(pq.ParquetFile(path).metadata.metadata[b"swarmtrace.distances"])
        n, m = meta["rows"], meta["cols"]
        d = np.zeros((n, m))
        d[np.asarray(t["row"]), np.asarray(t["col"])] = np.asarray(t["distance"])
        p = (d[:, :n] + d[:, :n].T) / 2
        j = np.eye(n) - np.ones((n, n)) / n
        lam = np.sort(np.linalg.eigvalsh(-0.5 * j @ (p ** 2) @ j))[::-1]
        pos = lam[lam > 1e-12 * max(abs(lam[0]), 1.0)].sum()
        out[str(int(gd.name[4:]))] = None if pos <= 0 else (max(lam[0], 0) + max(lam[1], 0)) / pos
    return out


def problems_of(res, console, want):
    problems = [f"console: {c.strip()}" for c in console]
    if res is None:
        return problems + ["the driver wrote no result (the page's script failed?)"]
    if not res.get("changed") or res.get("first") == res.get("second"):
        problems.append(f"the slider did not change the map (generation {res.get('first')} → {res.get('second')})")
    if not res.get("polylines"):
        problems.append("a click on a point drew no paths")
    if "Recorded" not in res.get("source", ""):
        problems.append(f"generation 0's paths not said to be recorded: {res.get('source')!r}")
    if "Re-simulated" not in res.get("source1", "") or not res.get("polylines1"):
        problems.append(f"generation 1's paths not drawn or not said to be re-simulated: {res.get('source1')!r}")
    if "genome" not in res.get("tip", "") or "fitness" not in res.get("tip", "") or res.get("tipShown") != "block":
        problems.append(f"hover shows no id and fitness: {res.get('tip')!r}")
    for g, share in want.items():
        label = res.get("variance", {}).get(g, "")
        expect = "–" if share is None else f"{100 * share:.1f} %"
        if f"hold {expect} of the variance" not in label:
            problems.append(f"generation {g}: variance label {label!r}, NumPy says {expect}")
    return problems


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", help="the swarmtrace binary")
    ap.add_argument("--keep", type=Path, help="keep screenshots in this directory")
    args = ap.parse_args()
    binary = args.bin or os.environ.get("SWARMTRACE_BIN") or str(
        Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")) / "release" / "swarmtrace")
    work = Path(tempfile.mkdtemp(prefix="check-explore-"))
    try:
        run, out = work / "run", work / "explore"
        for cmd in ([binary, "evolve", "--pipeline", str(ROOT / "pipelines" / "smoke.toml"), "--task",
                     "resource-sharing", "--treatment", "SC", "--run", "0", "--out", str(run), "-q"],
                    [binary, "explore", str(run), "--out", str(out), "-q"]):
            r = subprocess.run(cmd, capture_output=True, text=True)
            if r.returncode != 0:
                sys.exit(f"check_explore: {' '.join(cmd)} failed:\n{r.stderr}")
        page = out / "index.html"
        problems, colours, share = check_report.check(page, work)
        # A map of ten points on a light ground is mostly white: only the colour count of
        # the screenshot check applies.
        problems = [p for p in problems if "% white" not in p]
        want = shares(run)
        res, console = drive(page, work)
        problems += problems_of(res, console, want)
        # Negative control: a disconnected slider must be caught.
        broken = work / "broken-slider.html"
        broken.write_text(page.read_text().replace('gen.addEventListener("input"', 'gen.addEventListener("x-input"'))
        bres, bconsole = drive(broken, work)
        if not any("slider" in p for p in problems_of(bres, bconsole, want)):
            sys.exit("check_explore: the checks did not catch a disconnected slider")
        if args.keep:
            args.keep.mkdir(parents=True, exist_ok=True)
            for f in work.glob("*.png"):
                shutil.copy(f, args.keep / f.name)
        if problems:
            print(f"check_explore: {page} FAILED:", file=sys.stderr)
            for p in problems:
                print(f"  {p}", file=sys.stderr)
            sys.exit(1)
        print(f"check_explore: the explorer opens with no console messages or network requests "
              f"(screenshot {colours} colours, {100 * share:.1f}% non-white); the slider changes the "
              f"map; a click draws {res['polylines']} path segments (recorded) and "
              f"{res['polylines1']} (re-simulated); hover shows the numbers; the variance labels of "
              f"{len(want)} generations match NumPy")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
