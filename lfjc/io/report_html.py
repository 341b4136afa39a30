"""One self-contained HTML file from a report in Markdown (standard library only).

The reports of this project use a small part of Markdown, and only that part is converted:
ATX headings (``#`` to ``####``), paragraphs, ``- `` lists, pipe tables (a header row, a
``|---|`` row, body rows), images ``![alt](path)`` (PNG, SVG, JPEG read from disk relative to
the report and embedded as base64 ``data:`` URIs, so the file needs nothing beside it), links
``[text](url)`` and code spans. Everything else is text, escaped.
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

MIME = {".png": "image/png", ".svg": "image/svg+xml", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}
STYLE = ("body{font-family:sans-serif;max-width:62em;margin:2em auto;padding:0 1em;line-height:1.4}"
         "table{border-collapse:collapse;margin:0.6em 0}th,td{border:1px solid #bbb;padding:2px 6px;"
         "text-align:left}th{background:#eee}code{background:#f3f3f3;padding:0 2px}"
         "img{max-width:100%;height:auto;display:block;margin:0.6em 0}")
_IMAGE = re.compile(r"!\[([^\]]*)\]\(([^)\s]+)\)")
_LINK = re.compile(r"\[([^\]]+)\]\(([^)\s]+)\)")
_CODE = re.compile(r"`([^`]+)`")


def _data_uri(src: str, base: Path) -> str | None:
    path = (base / src) if not Path(src).is_absolute() else Path(src)
    mime = MIME.get(path.suffix.lower())
    if mime is None or not path.is_file():
        return None
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def inline(text: str, base: Path) -> str:
    """Code spans, images and links of one line of Markdown as HTML (the rest escaped)."""
    parts, pos = [], 0
    pattern = re.compile(f"{_CODE.pattern}|{_IMAGE.pattern}|{_LINK.pattern}")
    for m in pattern.finditer(text):
        parts.append(html.escape(text[pos:m.start()], quote=False))
        code, alt, src, label, url = m.groups()
        if code is not None:
            parts.append(f"<code>{html.escape(code, quote=False)}</code>")
        elif src is not None:
            uri = _data_uri(src, base)
            if uri is None:  # not an embeddable image (a PDF figure, a missing file): its name
                parts.append(f"[{html.escape(alt)}: {html.escape(src)}]")
            else:
                parts.append(f'<img alt="{html.escape(alt)}" src="{uri}">')
        else:
            uri = url if url.startswith(("http://", "https://", "#")) else None
            parts.append(f'<a href="{html.escape(uri)}">{html.escape(label)}</a>' if uri
                         else html.escape(label, quote=False))
        pos = m.end()
    parts.append(html.escape(text[pos:], quote=False))
    return "".join(parts)


def _cells(row: str) -> list[str]:
    return [c.strip() for c in row.strip().strip("|").split("|")]


def markdown_to_html(text: str, base, title: str = "report") -> str:
    """The HTML document of Markdown ``text``; images relative to directory ``base``."""
    base = Path(base)
    out, para, items = [], [], []
    lines = text.splitlines()

    def flush():
        if para:
            out.append("<p>" + " ".join(inline(p, base) for p in para) + "</p>")
            para.clear()
        if items:
            out.append("<ul>" + "".join(f"<li>{inline(i, base)}</li>" for i in items) + "</ul>")
            items.clear()
    i = 0
    while i < len(lines):
        line = lines[i].rstrip()
        h = re.match(r"^(#{1,4})\s+(.*)$", line)
        if not line.strip():
            flush()
        elif h:
            flush()
            n = len(h.group(1))
            out.append(f"<h{n}>{inline(h.group(2), base)}</h{n}>")
        elif line.startswith("|") and i + 1 < len(lines) and re.match(r"^\|[\s:|-]+\|?$", lines[i + 1].strip()):
            flush()
            head = "".join(f"<th>{inline(c, base)}</th>" for c in _cells(line))
            rows = []
            i += 2
            while i < len(lines) and lines[i].strip().startswith("|"):
                rows.append("<tr>" + "".join(f"<td>{inline(c, base)}</td>" for c in _cells(lines[i])) + "</tr>")
                i += 1
            out.append(f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>")
            continue
        elif line.startswith("- "):
            if para:
                flush()
            items.append(line[2:])
        elif items and line.startswith("  "):
            items[-1] += " " + line.strip()
        else:
            if items:
                flush()
            para.append(line.strip())
        i += 1
    flush()
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>\n"
            + "\n".join(out) + "\n</body></html>\n")


def write_report_html(md_path, html_path=None) -> Path:
    """``report.html`` beside ``md_path`` (or at ``html_path``), written atomically."""
    from lfjc.core.atomic import write_text_atomic
    md_path = Path(md_path)
    html_path = Path(html_path) if html_path is not None else md_path.with_suffix(".html")
    text = md_path.read_text()
    first = next((ln.lstrip("# ").strip() for ln in text.splitlines() if ln.startswith("# ")), "report")
    write_text_atomic(html_path, markdown_to_html(text, md_path.parent, first))
    return html_path
