"""``report.html``: a run's ``report.md`` as one self-contained page to send to a colleague.

The page is the report rendered by Python-Markdown (tables, fenced code, heading anchors) with

* every image that names a file of the run directory embedded as a ``data:`` URI, so the page
  shows its figures wherever it is opened;
* the stylesheet inline, with system fonts only: the page makes no request of any kind;
* links into the run directory (``deviations.md``, the video) left relative, so they work
  while the page sits in its run directory;
* a note at the top saying which run directory and which ``report.md`` (by SHA-256) it came from.

Raw HTML in the Markdown is escaped, not passed through: a label or scenario name is text.
"""
from __future__ import annotations

import base64
import hashlib
import html
import mimetypes
import xml.etree.ElementTree as etree
from pathlib import Path

import markdown
from markdown.extensions import Extension
from markdown.treeprocessors import Treeprocessor

from lhl_mujoco import __version__
from lhl_mujoco.runs.rundir import RunDirectory

__all__ = ["render_html", "write_report_html", "REPORT_HTML", "STYLE"]

REPORT_HTML = "report.html"

#: Image types a browser shows from a ``data:`` URI.
_IMAGE_TYPES = {".png": "image/png", ".svg": "image/svg+xml", ".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".gif": "image/gif"}

STYLE = """
:root { color-scheme: light dark; --fg: #1d2125; --bg: #ffffff; --muted: #5f6b76; --rule: #d0d7de; --head: #f3f5f7;
        --link: #0b5cad; --code: #f3f5f7; }
@media (prefers-color-scheme: dark) {
  :root { --fg: #e6e8ea; --bg: #16191c; --muted: #9aa5b1; --rule: #3a4149; --head: #22272d; --link: #6cb6ff; --code: #22272d; }
  img { background: #ffffff; }
}
* { box-sizing: border-box; }
html { font-size: 16px; }
body { margin: 0 auto; padding: 1.5rem 1.25rem 3rem; max-width: 72rem; color: var(--fg); background: var(--bg);
       font-family: system-ui, -apple-system, "Segoe UI", Roboto, "Helvetica Neue", Arial, "Noto Sans", "DejaVu Sans", sans-serif;
       line-height: 1.55; }
h1, h2, h3 { line-height: 1.25; margin: 1.8em 0 0.6em; }
h1 { font-size: 1.8rem; margin-top: 0.4em; }
h2 { font-size: 1.4rem; border-bottom: 1px solid var(--rule); padding-bottom: 0.25em; }
h3 { font-size: 1.15rem; }
a { color: var(--link); }
p, li { max-width: 60rem; }
code, pre { font-family: ui-monospace, "SFMono-Regular", Menlo, Consolas, "DejaVu Sans Mono", monospace; font-size: 0.9em; }
code { background: var(--code); padding: 0.1em 0.3em; border-radius: 3px; }
pre { background: var(--code); padding: 0.75em 1em; border-radius: 6px; overflow-x: auto; }
pre code { background: none; padding: 0; }
blockquote { margin: 1em 0; padding: 0.5em 1em; border-left: 4px solid #d9822b; background: var(--head); }
.table-wrap { overflow-x: auto; margin: 1em 0; }
table { border-collapse: collapse; font-size: 0.92rem; }
th, td { border: 1px solid var(--rule); padding: 0.3em 0.65em; text-align: left; vertical-align: top; }
th { background: var(--head); }
tbody tr:nth-child(even) { background: color-mix(in srgb, var(--head) 55%, transparent); }
td { font-variant-numeric: tabular-nums; }
img { display: block; max-width: 100%; height: auto; margin: 1em 0 0.3em; border: 1px solid var(--rule); }
.provenance { color: var(--muted); font-size: 0.88rem; border: 1px solid var(--rule); border-radius: 6px;
              padding: 0.6em 1em; margin-bottom: 1.5em; }
.provenance p { margin: 0.2em 0; max-width: none; }
@media print { body { max-width: none; } .table-wrap { overflow: visible; } img { break-inside: avoid; } }
""".strip()


class _EmbedImages(Treeprocessor):
    """Replace each ``<img src>`` naming a file of the run directory by a ``data:`` URI; wrap tables."""

    def __init__(self, md, root: Path):
        super().__init__(md)
        self.root = root
        self.embedded: list[str] = []

    def run(self, root):
        for img in root.iter("img"):
            src = img.get("src", "")
            path = self._local(src)
            if path is not None:
                mime = _IMAGE_TYPES.get(path.suffix.lower()) or mimetypes.guess_type(path.name)[0] or "application/octet-stream"
                img.set("src", f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}")
                img.set("title", src)
                self.embedded.append(src)
        for parent in list(root.iter()):  # wide tables scroll inside the page, not the page itself
            for i, child in enumerate(list(parent)):
                if child.tag == "table":
                    wrap = etree.Element("div", {"class": "table-wrap"})
                    parent.remove(child)
                    wrap.append(child)
                    parent.insert(i, wrap)

    def _local(self, src: str):
        if not src or ":" in src or src.startswith(("/", "#")):
            return None  # a URL, an absolute path or an anchor: not a file of the run directory
        path = (self.root / src.split("#", 1)[0].split("?", 1)[0]).resolve()
        if not path.is_relative_to(self.root.resolve()) or not path.is_file():
            return None
        return path


class _RunDirImages(Extension):
    def __init__(self, root: Path):
        super().__init__()
        self.root = root
        self.processor = None

    def extendMarkdown(self, md):
        md.preprocessors.deregister("html_block")  # raw HTML is shown as text, never passed through
        md.inlinePatterns.deregister("html")
        self.processor = _EmbedImages(md, self.root)
        md.treeprocessors.register(self.processor, "lhl_embed_images", 0)  # after inline parsing: <img> exist


def render_html(text: str, root, source: str = "report.md") -> str:
    """Render a run directory's Markdown report to one self-contained HTML page.

    Parameters
    ----------
    text : str
        The Markdown (``report.md``'s text).
    root : str or os.PathLike
        The run directory: images it holds are embedded, links stay relative to it.
    source : str
        The Markdown file's name, for the note on where the page came from.

    Returns
    -------
    str
        The HTML document.  An ``<img>`` that names no file of ``root`` is left as it is.
    """
    root = Path(root)
    ext = _RunDirImages(root)
    body = markdown.Markdown(extensions=["tables", "fenced_code", "toc", ext], output_format="html").convert(text)
    title = next((ln[2:].strip() for ln in text.splitlines() if ln.startswith("# ")), f"{root.name}/{source}")
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
    n_img = len(ext.processor.embedded) if ext.processor else 0
    where = html.escape(str(root.resolve()))
    others = [f'<a href="{n}">{n}</a>' for n in ("deviations.md", "metrics.json") if (root / n).is_file()]
    note = (f'<div class="provenance">'
            f"<p>This page is <code>{html.escape(source)}</code> of the run directory <code>{where}</code> "
            f"(SHA-256 <code>{digest[:16]}</code>&hellip;, listed in that directory's <a href='manifest.json'>manifest.json</a>), "
            f"rendered by lhl_mujoco {html.escape(__version__)} into one self-contained file: "
            f"{'its figure is' if n_img == 1 else f'its {n_img} figures are'} embedded and it loads nothing from anywhere.</p>"
            f"<p>Links to other files of the run ({', '.join(others + ['the video, where there is one'])}) are relative: "
            "they work while this file sits in its run directory.</p></div>")
    return ("<!DOCTYPE html>\n"
            '<html lang="en">\n<head>\n<meta charset="utf-8">\n'
            '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
            "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; img-src data:; style-src 'unsafe-inline'\">\n"
            '<link rel="icon" href="data:,">\n'
            f'<meta name="generator" content="lhl_mujoco {html.escape(__version__)}">\n'
            f"<title>{html.escape(title)}</title>\n<style>\n{STYLE}\n</style>\n</head>\n"
            f"<body>\n{note}\n<main>\n{body}\n</main>\n</body>\n</html>\n")


def write_report_html(rd: RunDirectory, text: str, name: str = REPORT_HTML, source: str = "report.md") -> Path:
    """Write :func:`render_html` of ``text`` into the run directory, atomically.

    Like every file of the run it is renamed into place when complete and listed (with its
    hash) in ``manifest.json`` when the run finishes.

    Parameters
    ----------
    rd : RunDirectory
        The open run directory (its figures must already be written).
    text : str
        The Markdown report, as written to ``source``.
    name : str
        The page's file name in the run directory.
    source : str
        The Markdown file it renders.

    Returns
    -------
    pathlib.Path
        The page's path.
    """
    return rd.write_text(name, render_html(text, rd.path, source))
