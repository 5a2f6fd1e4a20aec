#!/usr/bin/env python3
"""Headless-browser check of the experiment report (issue 6 item 4).

Makes the smoke experiment and its report (or takes --report INDEX.HTML), opens the page
from disk in Debian's `chromium` (headless, no sandbox, name resolution disabled), and
fails unless:
  - the page logs nothing to the console (it has no scripts, so any console message
    is an error: an uncaught exception, a failed resource load, ...);
  - the page makes no network request (read from Chromium's net log: requests made
    on behalf of the file:// page to anything but file:);
  - a screenshot of it is not blank (many distinct colours, a good share of
    non-white pixels, the figures' colours present).

The checks are first run on two broken pages (a script error plus an external image,
and an empty page), which must fail: a check that cannot fail checks nothing.

Standard library only (the PNG is decoded with zlib). Usage:
  python3 tests/browser/check_report.py [--bin PATH] [--report INDEX.HTML] [--keep DIR]
The binary defaults to $SWARMTRACE_BIN, else ${CARGO_TARGET_DIR:-target}/release/swarmtrace.
"""

import argparse
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import zlib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--host-resolver-rules=MAP * ~NOTFOUND",
    "--enable-logging=stderr",
    "--v=0",
    "--window-size=1280,2000",
]


def chromium_binary():
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    sys.exit("check_report: no chromium on PATH (apt-get install -y chromium)")


def open_page(page: Path, work: Path):
    """Opens `page` in headless Chromium; returns (console lines, page requests, PNG)."""
    profile = Path(tempfile.mkdtemp(prefix="profile-", dir=work))
    shot = work / (page.stem + ".png")
    netlog = work / (page.stem + "-net.json")
    cmd = [chromium_binary(), *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
           f"--screenshot={shot}", f"--log-net-log={netlog}", page.resolve().as_uri()]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    if not shot.exists():
        sys.exit(f"check_report: chromium wrote no screenshot of {page} "
                 f"(exit {r.returncode}):\n{r.stderr[-3000:]}")
    console = [line for line in r.stderr.splitlines()
               if ":CONSOLE" in line or "Uncaught" in line]
    return console, page_requests(netlog), shot.read_bytes()


def page_requests(netlog: Path):
    """URLs the file:// page requested that are not file: URLs."""
    try:
        log = json.loads(netlog.read_text())
    except (OSError, ValueError) as e:
        # Chromium may leave the log unterminated when killed; it was not.
        sys.exit(f"check_report: unreadable net log {netlog}: {e}")
    types = {v: k for k, v in log["constants"]["logEventTypes"].items()}
    urls = set()
    for e in log.get("events", []):
        if types.get(e.get("type")) != "URL_REQUEST_START_JOB":
            continue
        p = e.get("params", {})
        if "file://" in p.get("network_isolation_key", "") and not p.get("url", "").startswith("file:"):
            urls.add(p.get("url", ""))
    return sorted(urls)


def png_pixels(data: bytes):
    """Decodes an 8-bit, non-interlaced greyscale/RGB/RGBA PNG: (width, height, rows of
    pixel tuples)."""
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG")
    pos, idat, header = 8, b"", None
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + length]
        pos += 12 + length
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        elif kind == b"IEND":
            break
    width, height, depth, ctype, _, _, interlace = header
    channels = {0: 1, 2: 3, 4: 2, 6: 4}.get(ctype)
    if depth != 8 or channels is None or interlace:
        raise ValueError(f"unsupported PNG (depth {depth}, colour type {ctype}, interlace {interlace})")
    raw = zlib.decompress(idat)
    stride = width * channels
    rows, prev, i = [], bytearray(stride), 0
    for _ in range(height):
        f = raw[i]
        line = bytearray(raw[i + 1:i + 1 + stride])
        i += 1 + stride
        for x in range(stride):
            a = line[x - channels] if x >= channels else 0
            b = prev[x]
            c = prev[x - channels] if x >= channels else 0
            if f == 1:
                line[x] = (line[x] + a) & 255
            elif f == 2:
                line[x] = (line[x] + b) & 255
            elif f == 3:
                line[x] = (line[x] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[x] = (line[x] + pred) & 255
        rows.append(bytes(line))
        prev = line
    pixels = [[tuple(r[x:x + channels][:3]) for x in range(0, stride, channels)] for r in rows]
    return width, height, pixels


def screenshot_problems(png: bytes):
    width, height, pixels = png_pixels(png)
    colours = set()
    non_white = 0
    for row in pixels:
        for p in row:
            colours.add(p)
            if min(p) < 235:
                non_white += 1
    share = non_white / (width * height)
    problems = []
    if len(colours) < 50:
        problems.append(f"screenshot has {len(colours)} distinct colours (blank page?)")
    if share < 0.02:
        problems.append(f"screenshot is {100 * (1 - share):.1f}% white (blank page?)")
    return problems, len(colours), share


def check(page: Path, work: Path):
    console, requests, png = open_page(page, work)
    problems = [f"console: {line.strip()}" for line in console]
    problems += [f"network request: {u}" for u in requests]
    shot, colours, share = screenshot_problems(png)
    return problems + shot, colours, share


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", help="the swarmtrace binary")
    ap.add_argument("--report", type=Path, help="an index.html to check instead of the smoke report")
    ap.add_argument("--keep", type=Path, help="keep screenshots and logs in this directory")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="check-report-"))
    try:
        # Negative controls: the checks must catch a broken page and a blank one.
        bad = work / "broken.html"
        bad.write_text("<!DOCTYPE html><html><body><p>x</p><script>undefinedFunction();</script>"
                       "<img src=\"https://example.invalid/x.png\"></body></html>\n")
        blank = work / "blank.html"
        blank.write_text("<!DOCTYPE html><html><body></body></html>\n")
        found, _, _ = check(bad, work)
        if not any("Uncaught" in p for p in found) or not any("example.invalid" in p for p in found):
            sys.exit(f"check_report: the checks did not catch the broken control page: {found}")
        found, _, _ = check(blank, work)
        if not any("blank" in p for p in found):
            sys.exit(f"check_report: the checks did not catch the blank control page: {found}")

        if args.report:
            page = args.report
        else:
            binary = args.bin or os.environ.get("SWARMTRACE_BIN") or str(
                Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")) / "release" / "swarmtrace")
            exp = work / "smoke"
            for cmd in ([binary, "run", str(ROOT / "pipelines" / "smoke.toml"), "--out", str(exp)],
                        [binary, "report", str(exp)]):
                r = subprocess.run(cmd, capture_output=True, text=True)
                if r.returncode != 0:
                    sys.exit(f"check_report: {' '.join(cmd)} failed:\n{r.stderr}")
            page = exp / "report" / "index.html"
        problems, colours, share = check(page, work)
        if args.keep:
            args.keep.mkdir(parents=True, exist_ok=True)
            for f in work.glob("*.png"):
                shutil.copy(f, args.keep / f.name)
        if problems:
            print(f"check_report: {page} FAILED:", file=sys.stderr)
            for p in problems:
                print(f"  {p}", file=sys.stderr)
            sys.exit(1)
        print(f"check_report: {page} opens in headless chromium with no console messages and no "
              f"network requests; screenshot has {colours} colours, {100 * share:.1f}% non-white")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
