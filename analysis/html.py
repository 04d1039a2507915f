"""``report.html``: one self-contained page per output folder, built from its files.

:func:`write_report` reads what a ``paper``, ``run`` or ``ablate`` folder
holds — ``summary.md`` (headings, paragraphs, bullets and pipe tables, as
:mod:`pgmarl_sumo.analysis.markdown` writes them), the per-episode CSV records, every PNG
figure, and ``manifest.json`` or ``config.json`` — and writes them into one HTML
file with the images embedded as base64, so the page opens anywhere without the
folder. A summary with a ``## Verdict`` section (a ``run``'s) opens with it, and
the rest of its tables follow collapsed. :func:`write_replays` writes the page of
a folder's replays beside it, never touching ``report.html``.
"""

from __future__ import annotations

import base64
import html
import json
import re
from pathlib import Path

import pandas as pd

__all__ = ["markdown_html", "write_replays", "write_report"]

RECORDS = ("episodes.csv", "eval.csv", "table.csv", "ablation.csv", "closures.csv", "timing.csv")
"""Record files shown as tables, in this order, when present."""
MAX_ROWS = 300
"""Rows shown of a record file; the page says how many were left out."""
CONFIGS = ("manifest.json", "config.json")
FIGURE_ORDER = ("map", "routes_", "closures", "boxes")
"""Figures whose names start so come first, in this order; the others follow by name."""

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2rem auto; max-width: 75rem; padding: 0 1rem;
       color: #222; line-height: 1.45; }
table { border-collapse: collapse; margin: 0.8rem 0; font-size: 0.85rem; }
th, td { border: 1px solid #ccc; padding: 0.2rem 0.5rem; }
td { white-space: nowrap; }
th { background: #f0f0f0; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
figure { margin: 1rem 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9rem; color: #555; }
pre { background: #f7f7f7; padding: 0.8rem; overflow-x: auto; font-size: 0.8rem; }
code { background: #f3f3f3; padding: 0 0.2rem; }
.scroll { overflow-x: auto; }
.verdict li { margin: 0.2rem 0; }
.verdict th { white-space: normal; }
details > summary { cursor: pointer; font-weight: 600; margin: 0.6rem 0; }
"""
VERDICT = "## Verdict"
"""The heading of the section a report opens with."""


def _inline(text: str) -> str:
    """Escaped text with `code` and **bold** spans."""
    out = html.escape(text, quote=False)
    out = re.sub(r"`([^`]+)`", r"<code>\1</code>", out)
    return re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", out)


def _cells(line: str) -> list[str]:
    body = line.strip().removeprefix("|").removesuffix("|")
    return [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", body)]


def _table(lines: list[str]) -> str:
    head, align, *rows = lines
    right = [c.endswith(":") for c in _cells(align)]

    def row(cells: list[str], tag: str) -> str:
        return "<tr>" + "".join(
            f'<{tag}{" class=num" if tag == "td" and r else ""}>{_inline(c)}</{tag}>'
            for c, r in zip(cells, right, strict=False)) + "</tr>"

    return ('<div class="scroll"><table><thead>' + row(_cells(head), "th") + "</thead><tbody>"
            + "".join(row(_cells(r), "td") for r in rows) + "</tbody></table></div>")


def markdown_html(text: str) -> str:
    """HTML of the markdown subset the reports use: ``#`` headings, paragraphs, ``-``
    bullets and pipe tables (a table without body rows is left out)."""
    blocks, out = re.split(r"\n\s*\n", text.strip()), []
    for block in blocks:
        lines = block.splitlines()
        if all(line.lstrip().startswith("|") for line in lines) and len(lines) >= 2:
            if len(lines) > 2:
                out.append(_table(lines))
        elif lines[0].startswith("#"):
            level = min(len(lines[0]) - len(lines[0].lstrip("#")) + 1, 6)
            out.append(f"<h{level}>{_inline(lines[0].lstrip('#').strip())}</h{level}>")
            if lines[1:]:
                out.append(markdown_html("\n".join(lines[1:])))
        elif all(line.startswith("- ") for line in lines):
            out.append("<ul>" + "".join(f"<li>{_inline(line[2:])}</li>" for line in lines)
                       + "</ul>")
        else:
            out.append(f"<p>{_inline(' '.join(lines))}</p>")
    return "\n".join(out)


def _records(path: Path) -> str:
    df = pd.read_csv(path, keep_default_na=False)
    if df.empty:
        return ""
    note = (f"<p>First {MAX_ROWS} of {len(df)} rows; the file holds them all.</p>"
            if len(df) > MAX_ROWS else f"<p>{len(df)} rows.</p>")
    table = df.head(MAX_ROWS).to_html(index=False, border=0, float_format=lambda x: f"{x:.4g}")
    return (f"<details><summary><code>{path.name}</code></summary>{note}"
            f'<div class="scroll">{table}</div></details>')


def _image(path: Path) -> str:
    kind = "gif" if path.suffix == ".gif" else "png"
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    caption = html.escape(path.stem.replace("_", " "))
    return (f'<figure><img alt="{caption}" src="data:image/{kind};base64,{data}">'
            f"<figcaption>{caption} (<code>{html.escape(path.name)}</code>)</figcaption></figure>")


def _page(title: str, parts: list[str]) -> str:
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>\n"
            + "\n".join(parts) + "\n</body></html>\n")


def _summary_parts(text: str) -> list[str]:
    """The summary as HTML: with a verdict section, the head and the verdict open and every other
    section collapsed; else all of it."""
    if f"\n{VERDICT}\n" not in f"\n{text}":
        return [markdown_html(text)]
    head, _, rest = text.partition(f"{VERDICT}\n")
    verdict, sep, others = rest.partition("\n## ")
    parts = [markdown_html(head), f'<section class="verdict">{markdown_html(VERDICT + chr(10) + verdict)}'
             "</section>"]
    if sep:
        parts.append(f"<details><summary>All tables</summary>{markdown_html('## ' + others)}</details>")
    return parts


def _shortened(value: object) -> object:
    """``value`` with every list cut to its first :data:`MAX_ROWS` items and a note of how many more
    (a run's manifest records each closure and each job's command line; the file holds them all)."""
    if isinstance(value, dict):
        return {k: _shortened(v) for k, v in value.items()}
    if isinstance(value, list):
        more = [f"... {len(value) - MAX_ROWS} more in the file"] if len(value) > MAX_ROWS else []
        return [_shortened(v) for v in value[:MAX_ROWS]] + more
    return value


def write_report(folder: str | Path) -> Path:
    """Write ``folder/report.html`` from the folder's files; returns its path."""
    folder = Path(folder)
    summary = folder / "summary.md"
    text = summary.read_text() if summary.is_file() else f"# {folder.name}"
    title = text.splitlines()[0].lstrip("# ").strip() if text else folder.name
    parts = _summary_parts(text)
    figures = sorted(folder.glob("*.png"), key=lambda p: (
        next((i for i, pre in enumerate(FIGURE_ORDER) if p.stem.startswith(pre)),
             len(FIGURE_ORDER)), p.stem))
    if figures:
        parts += ["<h2>Figures</h2>", *(_image(p) for p in figures)]
    if (folder / "trajectories.parquet").is_file():
        parts.append("<p>Replays: <code>pgmarl-sumo replay FOLDER --strategy S --episode K</code> writes "
                     "<code>replay_S_K.gif</code> and <code>replays.html</code> beside this page, which it "
                     "never rewrites.</p>")
    tables = [t for t in (_records(folder / n) for n in RECORDS if (folder / n).is_file()) if t]
    if tables:
        parts += ["<h2>Records</h2>", *tables]
    for name in CONFIGS:
        if (folder / name).is_file():
            config = json.dumps(_shortened(json.loads((folder / name).read_text())), indent=1)
            parts += [f"<details><summary>Configuration (<code>{name}</code>)</summary>",
                      f"<pre>{html.escape(config)}</pre></details>"]
            break
    out = folder / "report.html"
    out.write_text(_page(title, parts), encoding="utf-8")
    return out


def write_replays(folder: str | Path, out: str | Path | None = None) -> Path:
    """Write the page of every ``replay_*.gif`` in ``folder`` (default ``folder/replays.html``), each
    embedded, with a link to the folder's ``report.html``; returns its path."""
    folder = Path(folder)
    out = Path(out) if out is not None else folder / "replays.html"
    replays = sorted(folder.glob("replay_*.gif"))
    parts = [f"<h1>Replays of {html.escape(folder.name)}</h1>",
             '<p>The run\'s report: <a href="report.html">report.html</a>. Each replay was written by '
             "<code>pgmarl-sumo replay</code>.</p>", *(_image(p) for p in replays)]
    out.write_text(_page(f"Replays of {folder.name}", parts), encoding="utf-8")
    return out
