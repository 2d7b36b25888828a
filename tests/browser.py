"""Headless Chromium (Debian's ``chromium``) for tests: open a local HTML page, screenshot it, and report what a
reader would see go wrong: console errors and images or videos that did not load.

No DevTools protocol; two short Chromium runs.

1. The probe: ``--dump-dom`` of a *probe copy* of the page (its own HTML with a ``<base>`` at the page's folder,
   so relative links resolve as in the original, and a small script first in ``<head>``) under
   ``--virtual-time-budget`` (Chromium waits for the page's loads and runs its timers before dumping). The
   script records, as JSON in a ``<script type="application/json">`` element that ``--dump-dom`` prints:

   * errors: uncaught exceptions, unhandled rejections, ``console.error`` calls, resources that failed to load
     (the ``error`` events of ``<img>``, ``<video>``, ``<script>``, ``<link>``...) and CSP violations;
   * every ``<img>`` (loaded: ``complete`` and ``naturalWidth > 0``) and ``<video>``/``<audio>`` (loaded:
     metadata read, ``readyState >= 1``, no ``error``, ``videoWidth > 0``) with its box on the page, at the
     ``load`` event, after each media event and every 250 ms (virtual) after it (for scripts that render
     late); media elements delay ``load`` until their first frame is decoded or they fail, so a playable
     video already shows ``readyState`` 4 there;
   * every URL the page references or fetched (to find network references), the title, text and height.

   ``--enable-logging=stderr`` adds Chromium's own console log (every level as ``INFO:CONSOLE`` lines: it
   does not tell errors from logs; uncaught exceptions are taken from it too).
2. The screenshot: ``--screenshot`` of the original page, by default *without* virtual time. Under virtual
   time a video's first frame was never painted (a black box) once the page also held a few large images,
   and ``requestVideoFrameCallback`` fired in only 5 of 8 runs; without it Chromium captures right after
   ``load``, which the video delays until its frame is decoded, and the frame shows (10 of 10 runs). A page
   that styles itself after ``load`` (Snakemake's report: Tailwind's runtime CSS) wants a
   ``screenshot_budget_ms`` instead, at the cost of black videos.

Chromium is started with the flags an offline machine needs (without the networking ones it stalls), a new
empty profile, a subprocess timeout, and its process group killed afterwards.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

BINARIES = ("chromium", "chromium-browser")
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--hide-scrollbars",
    "--mute-audio",
)
PROBE_ID = "grip-browser-probe"
LOCAL_SCHEMES = ("file:", "data:", "blob:", "about:", "javascript:")
CONSOLE_LINE = re.compile(r':CONSOLE[:(]\d+\)?\] "(.*?)", source: (\S*) \(\d+\)$', re.S | re.M)
PROBE_JSON = re.compile(rf'<script type="application/json" id="{PROBE_ID}">(.*?)</script>', re.S)

PROBE_SCRIPT = """<script>(() => {
  const state = {errors: [], media: [], references: []};
  const text = (x) => { try { return typeof x === "string" ? x : (x && x.stack) || JSON.stringify(x); }
                        catch (e) { return String(x); } };
  const error = console.error.bind(console);
  console.error = (...args) => { state.errors.push("console.error: " + args.map(text).join(" ")); error(...args); };
  addEventListener("error", (e) => {
    if (e instanceof ErrorEvent) {
      const message = e.message.startsWith("Uncaught") ? e.message : "Uncaught " + e.message;
      state.errors.push(`${message} (${e.filename}:${e.lineno})`);
    }
    else if (e.target && e.target.tagName) {
      const t = e.target, m = t.error ? `: media error ${t.error.code} ${t.error.message}` : "";
      state.errors.push(`Failed to load <${t.tagName.toLowerCase()}> ${t.currentSrc || t.src || t.href}${m}`);
    }
    write();
  }, true);
  addEventListener("unhandledrejection", (e) => { state.errors.push("Unhandled rejection: " + text(e.reason)); });
  addEventListener("securitypolicyviolation", (e) => {
    state.errors.push(`CSP: ${e.violatedDirective} ${e.blockedURI}`);
  });
  const box = (n) => { const r = n.getBoundingClientRect();
                       return {x: r.left + scrollX, y: r.top + scrollY, width: r.width, height: r.height}; };
  const image = (i) => ({tag: "img", src: i.currentSrc || i.src, loaded: i.complete && i.naturalWidth > 0, box: box(i),
                         complete: i.complete, width: i.naturalWidth, height: i.naturalHeight});
  const video = (v) => ({tag: v.tagName.toLowerCase(), src: v.currentSrc || v.src, box: box(v),
                         loaded: v.readyState >= 1 && !v.error && (v.tagName !== "VIDEO" || v.videoWidth > 0),
                         ready_state: v.readyState, network_state: v.networkState,
                         error: v.error && {code: v.error.code, message: v.error.message},
                         width: v.videoWidth, height: v.videoHeight,
                         duration: isFinite(v.duration) ? v.duration : null});
  const write = () => {
    if (!document.documentElement) return;
    state.media = [...document.images].map(image).concat([...document.querySelectorAll("video, audio")].map(video));
    const urls = [...document.querySelectorAll("[src], [href], [poster]")].flatMap((n) => [n.src, n.href, n.poster]);
    const fetched = performance.getEntriesByType("resource").map((r) => r.name);
    state.references = [...new Set(urls.concat(fetched).filter((u) => typeof u === "string" && u))];
    state.loaded = document.readyState === "complete";
    state.title = document.title;
    state.text = document.body ? document.body.innerText.slice(0, 20000) : "";
    state.height = document.documentElement.scrollHeight;
    let out = document.getElementById("%(id)s");
    if (!out) { out = document.createElement("script"); out.type = "application/json"; out.id = "%(id)s"; }
    out.textContent = JSON.stringify(state).replace(/</g, "\\\\u003c");
    document.documentElement.appendChild(out);
  };
  addEventListener("load", () => { write(); setInterval(write, 250); });  /* scripts that render after load */
  for (const name of ["loadedmetadata", "loadeddata", "canplay", "stalled", "abort", "emptied"])
    addEventListener(name, write, true);
})();</script>"""
PROBE_SCRIPT = " ".join(line.strip() for line in PROBE_SCRIPT.replace("%(id)s", PROBE_ID).splitlines())  # one line


class BrowserError(RuntimeError):
    """Chromium timed out, failed, or printed no page."""


@dataclass
class PageReport:
    """What the browser saw. ``errors``: the page's console errors (see the module docstring); ``console``:
    every console message Chromium logged; ``media``: one dict per ``<img>``/``<video>``/``<audio>`` (``tag``,
    ``src``, ``loaded``, ``box`` {x, y, width, height} in page pixels and the element's state); ``references``:
    every URL referenced or fetched."""

    page: Path
    screenshot: Path
    probed: bool
    errors: list[str] = field(default_factory=list)
    console: list[str] = field(default_factory=list)
    media: list[dict[str, Any]] = field(default_factory=list)
    references: list[str] = field(default_factory=list)
    title: str = ""
    text: str = ""
    height: int = 0
    seconds: float = 0.0

    @property
    def not_loaded(self) -> list[dict[str, Any]]:
        return [m for m in self.media if not m["loaded"]]

    @property
    def external(self) -> list[str]:
        """References that are not local (file:, data:, blob:...): a page meant to render offline has none."""
        return [u for u in self.references if not u.startswith(LOCAL_SCHEMES)]

    def problems(self, offline: bool = True) -> list[str]:
        """Everything wrong, one line each: empty for a page that loaded cleanly."""
        out = [] if self.probed else [f"{self.page}: the probe wrote nothing (page never reached load?)"]
        out += [f"console error: {e}" for e in self.errors]
        out += [f"{m['tag']} not loaded: {m}" for m in self.not_loaded]
        out += [f"network reference: {u}" for u in self.external] if offline else []
        if not self.screenshot.is_file():
            out.append(f"no screenshot at {self.screenshot}")
        return out


def find_chromium() -> str | None:
    """The Chromium executable on PATH, or None."""
    return next((path for name in BINARIES if (path := shutil.which(name))), None)


def probe_copy(page: Path, folder: Path) -> Path:
    """Write ``page`` with a ``<base>`` at its folder and the probe script first in ``<head>`` into ``folder``."""
    source = page.read_text(encoding="utf-8", errors="replace")
    inject = f'<base href="{page.parent.resolve().as_uri()}/">{PROBE_SCRIPT}'
    head = re.search(r"<head\b[^>]*>", source, re.I) or re.search(r"<html\b[^>]*>", source, re.I)
    at = head.end() if head else 0
    target = folder / f"probe-{page.name}"
    target.write_text(source[:at] + inject + source[at:], encoding="utf-8")
    return target


def run_chromium(args: list[str], timeout_s: float) -> tuple[str, str]:
    """Run Chromium in its own process group: (stdout, stderr); the group is killed afterwards, and on timeout
    (``BrowserError``)."""
    proc = subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, errors="replace", start_new_session=True
    )
    try:
        stdout, stderr = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        _kill_group(proc.pid)
        stdout, stderr = proc.communicate()
        raise BrowserError(f"chromium timed out after {timeout_s} s: {stderr[-2000:]}") from None
    finally:
        _kill_group(proc.pid)  # helpers (zygote, GPU, renderer) left behind
    if proc.returncode != 0:
        raise BrowserError(f"chromium exited with {proc.returncode}: {stderr[-2000:]}")
    return stdout, stderr


def _kill_group(pgid: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, signal.SIGKILL)


def console_messages(stderr: str) -> list[str]:
    """The console messages in Chromium's ``--enable-logging=stderr`` output, as ``message (source)``."""
    return [f"{m.group(1)} ({m.group(2)})" for m in CONSOLE_LINE.finditer(stderr)]


def read_probe(dom: str) -> dict[str, Any] | None:
    """The probe's JSON in the dumped DOM, or None."""
    found = PROBE_JSON.search(dom)
    return json.loads(found.group(1)) if found else None


def open_page(
    page: Path,
    screenshot: Path,
    size: tuple[int, int] = (1280, 2400),
    budget_ms: int = 20000,
    screenshot_budget_ms: int | None = None,
    timeout_s: float = 120.0,
    binary: str | None = None,
) -> PageReport:
    """Load the local HTML file ``page`` in headless Chromium; write a ``size`` (W, H) screenshot PNG to
    ``screenshot`` and return what loaded and what failed. ``budget_ms``: the probe's virtual time;
    ``screenshot_budget_ms``: the screenshot's (None: none, see the module docstring). ``timeout_s``: per
    Chromium run. ``BrowserError`` without a browser, when Chromium fails, or on timeout."""
    import time

    binary = binary or find_chromium()
    if binary is None:
        raise BrowserError("no chromium on PATH (Debian: apt-get install chromium)")
    page, screenshot = Path(page).resolve(), Path(screenshot).resolve()
    screenshot.parent.mkdir(parents=True, exist_ok=True)
    screenshot.unlink(missing_ok=True)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="grip-chromium-") as tmp:
        probe = probe_copy(page, Path(tmp))
        common = [binary, *FLAGS, f"--window-size={size[0]},{size[1]}"]
        dom, log = run_chromium(
            [
                *common,
                f"--user-data-dir={_profile(tmp, 'probe')}",
                "--enable-logging=stderr",
                "--v=0",
                f"--virtual-time-budget={budget_ms}",
                "--dump-dom",
                probe.as_uri(),
            ],
            timeout_s,
        )
        dom, log = dom.replace(probe.as_uri(), page.as_uri()), log.replace(probe.as_uri(), page.as_uri())
        settle = [] if screenshot_budget_ms is None else [f"--virtual-time-budget={screenshot_budget_ms}"]
        run_chromium(
            [*common, f"--user-data-dir={_profile(tmp, 'shot')}", *settle, f"--screenshot={screenshot}", page.as_uri()],
            timeout_s,
        )
    state = read_probe(dom) or {}
    console = console_messages(log)
    errors = list(state.get("errors", []))
    errors += [m for m in console if m.startswith("Uncaught") and not any(m.split(" (")[0] in e for e in errors)]
    return PageReport(
        page=page,
        screenshot=screenshot,
        probed=bool(state),
        errors=errors,
        console=console,
        media=state.get("media", []),
        references=state.get("references", []),
        title=state.get("title", ""),
        text=state.get("text", ""),
        height=state.get("height", 0),
        seconds=round(time.perf_counter() - start, 2),
    )


def _profile(tmp: str, name: str) -> Path:
    """A new empty ``--user-data-dir``."""
    folder = Path(tmp) / f"profile-{name}"
    folder.mkdir()
    return folder
