"""report.html, the report as one self-contained page, opened in a real headless Chromium.

One short study is written once (a hybrid study on the analytic plant: seconds), with a stand-in
video so that the page written after the video is the one tested.  The browser tests need
Debian's ``chromium`` (``apt-get install chromium``; ``.ci/run`` installs it) and skip, saying
so, only where no Chromium binary exists (and fail there too under ``LHL_REQUIRE_CHROMIUM=1``, as in CI).
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest
from playwright.sync_api import sync_playwright

from lhl_mujoco.analysis import report
from lhl_mujoco.analysis.report_html import render_html
from lhl_mujoco.runs.rundir import MANIFEST
from lhl_mujoco.runs.studies import run_study

#: Where Chromium is looked for: $LHL_CHROMIUM, then the PATH, then Debian's path.
CHROMIUM = os.environ.get("LHL_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser") or \
    next((p for p in ("/usr/bin/chromium",) if os.path.isfile(p)), None)
#: Without the background-networking flags Chromium tries to reach its vendor's servers at start.
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
NO_CHROMIUM = "no Chromium binary (apt-get install chromium, or set LHL_CHROMIUM)"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("html") / "run"
    res = run_study("hybrid", ("stable",), seeds=(0,), workers=1, progress=False, plant="analytic", steps=(60,),
                    context=False, L_values=(0, 10))

    def fake_video(result, out, quality="draft"):  # a stand-in: the video itself is tested in test_studies
        path = Path(out) / "hybrid_switches.mp4"
        path.write_bytes(b"\0" * 64)
        return str(path)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(report, "render_video", fake_video)
        report.write_run(res, out, video=True, command="pytest report.html", figure_workers=1)
    return out


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None:
        if os.environ.get("LHL_REQUIRE_CHROMIUM"):  # CI (.ci/run) installs it: there a missing browser is a failure
            pytest.fail(f"{NO_CHROMIUM}, and LHL_REQUIRE_CHROMIUM is set")
        pytest.skip(NO_CHROMIUM)
    profile = tempfile.mkdtemp(prefix="lhl-chromium-")  # a fresh user-data dir
    try:
        with sync_playwright() as pw:
            ctx = pw.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS,
                                                        timeout=60_000)
            ctx.set_default_timeout(30_000)
            yield ctx
            ctx.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def _figures(out: Path) -> list[str]:
    return re.findall(r"^!\[[^\]]*\]\(([^)]+)\)$", (out / "report.md").read_text(), re.M)


@pytest.mark.slow
def test_report_html_is_a_file_of_the_run(run_dir):
    man = json.loads((run_dir / MANIFEST).read_text())
    page = (run_dir / "report.html").read_bytes()
    assert man["files"]["report.html"]["sha256"] == hashlib.sha256(page).hexdigest()
    assert not list(run_dir.glob(".report.html.tmp-*"))
    text = page.decode()
    figs = _figures(run_dir)
    assert len(figs) >= 5 and all((run_dir / f).is_file() for f in figs)
    assert text.count('src="data:image/png;base64,') == len(figs)  # every figure embedded ...
    assert not re.search(r'(src|href)="(https?:)?//', text) and "<script" not in text  # ... and nothing fetched
    assert "hybrid_switches.mp4" in text  # the page written after the video
    assert str(run_dir.resolve()) in text and hashlib.sha256((run_dir / "report.md").read_bytes()).hexdigest()[:16] in text


def test_raw_html_in_the_markdown_is_text(tmp_path):
    page = render_html('# t\n\n| a |\n|---|\n| <img src=x onerror="alert(1)"> |\n\n<script>alert(2)</script>\n', tmp_path)
    assert "<script>alert" not in page and "<img src=x" not in page and "&lt;script&gt;" in page
    assert "<table>" in page


def test_report_html_in_chromium(browser, run_dir):
    page = browser.new_page()
    console, errors = [], []
    page.on("console", lambda m: console.append(f"{m.type}: {m.text}"))
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto((run_dir / "report.html").as_uri(), wait_until="load")
    assert page.title().startswith("LHL-OAT on the MuJoCo arm")
    assert page.locator("h1").first.inner_text().startswith("LHL-OAT on the MuJoCo arm")
    assert page.locator("h2").count() >= 3 and page.locator("table").count() >= 3
    assert page.locator("th").first.is_visible()
    imgs = page.eval_on_selector_all("img", "els => els.map(e => [e.complete, e.naturalWidth, e.naturalHeight, e.title])")
    assert len(imgs) == len(_figures(run_dir)) >= 5
    broken = [t for complete, w, h, t in imgs if not (complete and w > 0 and h > 0)]
    assert not broken, f"images that did not load: {broken}"
    hrefs = page.eval_on_selector_all("a[href]", "els => els.map(e => e.href)")  # absolute, as the browser resolved them
    local = [unquote(urlparse(h).path) for h in hrefs if h.startswith("file:")]
    assert any(p.endswith("/deviations.md") for p in local) and any(p.endswith(".mp4") for p in local)
    assert all(Path(p).is_file() and Path(p).parent == run_dir.resolve() for p in local), local
    bad = [c for c in console if c.startswith(("error", "assert"))]
    assert not bad and not errors, f"console errors: {bad}, page errors: {errors}"
    page.close()


def _requests(ctx, url: str) -> list[str]:
    """Every request the page at ``url`` makes besides itself; each is refused, so none leaves the machine."""
    seen = []
    page = ctx.new_page()
    page.on("request", lambda r: seen.append(r.url))
    page.route("**/*", lambda route: route.continue_() if route.request.url == url else route.abort())
    page.goto(url, wait_until="load")
    page.close()
    return [u for u in seen if u != url and not u.startswith("data:")]


def test_report_html_makes_no_request(browser, run_dir, tmp_path):
    assert _requests(browser, (run_dir / "report.html").as_uri()) == []
    # the check itself: a page that fetches a font stylesheet and a local image is caught
    leaky = tmp_path / "leaky.html"
    leaky.write_text('<link rel="stylesheet" href="https://fonts.example.invalid/css"><img src="x.png"><p>x</p>')
    caught = _requests(browser, leaky.as_uri())
    assert any(u.startswith("https://fonts.example.invalid") for u in caught) and any(u.endswith("/x.png") for u in caught), caught


#: Markdown that must stay text in the page (issue 20): a link, an image, raw HTML, a backtick that
#: would close a code span, a table cell break.
HOSTILE_NAME = "x` [click](javascript:alert(1)) ![t](http:evil.example.com) <b>bold `y | z"
HOSTILE_TASK = "t [a](javascript:alert(2)) *em*"


@pytest.fixture(scope="module")
def hostile_run(tmp_path_factory):
    """A scenario named with Markdown, a task named with Markdown, and a --out path holding a newline."""
    from lhl_mujoco.cli._common import command_line
    from lhl_mujoco.runs.scenario import load_scenario, scenario_specs
    from lhl_mujoco.runs.studies import StudyResult, run_many

    base = tmp_path_factory.mktemp("hostile")
    scen = base / "s.toml"
    scen.write_text(f"name = '{HOSTILE_NAME}'\nseeds = [0]\n[plant]\nengine = \"analytic\"\n"
                    f"[[task]]\nreference = \"sinusoid\"\nsteps = 40\nname = '{HOSTILE_TASK}'\n")
    sc = load_scenario(scen)
    specs, fam = scenario_specs(sc, backend="numpy")
    res = StudyResult("scenario", run_many(specs, 1, progress=False), specs, fam, {"plant": "analytic", "seeds": [0]})
    out = base / "new\nline [x](javascript:alert(3))"
    report.write_run(res, out, video=False, command=command_line(["run", scen], [("--out", str(out))]), figure_workers=1)
    return out


@pytest.mark.slow
def test_markdown_in_user_text_stays_text(hostile_run):
    md = (hostile_run / "report.md").read_text()
    page = (hostile_run / "report.html").read_text()
    assert not re.search(r"<a [^>]*href=\"(javascript|http)", page, re.I) and not re.search(r"<img [^>]*src=\"http", page, re.I)
    assert "<b>bold" not in page and "<em>em</em>" not in page
    block = page.split("<pre><code>", 1)[1].split("</code></pre>", 1)[0]  # the Reproduce-with line
    assert "new\nline [x](javascript:alert(3))" in block.replace("&#x27;", "'") or "line [x](javascript:alert(3))" in block
    assert "--out" in block and md.count("Reproduce with:") == 1


@pytest.mark.slow
def test_markdown_in_user_text_in_chromium(browser, hostile_run):
    page = browser.new_page()
    page.goto((hostile_run / "report.html").as_uri(), wait_until="load")
    hrefs = page.eval_on_selector_all("a[href]", "els => els.map(e => e.getAttribute('href'))")
    assert not [h for h in hrefs if h.lower().startswith(("javascript", "http"))], hrefs
    srcs = page.eval_on_selector_all("img", "els => els.map(e => e.getAttribute('src').slice(0, 22))")
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs), srcs
    assert page.locator("b, strong").count() == page.locator("main strong").count()  # only the report's own bold
    from lhl_mujoco.analysis import figures
    captions = set(figures.CAPTIONS.values()) | set(figures.DIAGNOSTIC_CAPTIONS.values())
    ems = page.eval_on_selector_all("em", "els => els.map(e => e.textContent)")
    assert all(t in captions for t in ems), ems  # and its own italics: the figures' captions, whole
    text = page.locator("main").inner_text()
    assert "[click](javascript:alert(1))" in text and "![t](http:evil.example.com)" in text  # shown, literally
    pre = page.locator("pre").first.inner_text()
    assert "--out" in pre and "line [x](javascript:alert(3))" in pre  # the second line of the path stays in the block
    page.close()
