"""Small result tables, written as tab-separated text (for scripts) and as a standalone
HTML page (what the Snakemake report shows)."""

from __future__ import annotations

import html
from collections.abc import Sequence


def tsv(rows: Sequence[Sequence[str]]) -> str:
    return "\n".join("\t".join(r) for r in rows) + "\n"


def html_page(rows: Sequence[Sequence[str]], title: str) -> str:
    """The first row is the header."""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in rows[0])
    body = "\n".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows[1:])
    style = ("body{font-family:sans-serif} table{border-collapse:collapse} "
             "td,th{border:1px solid #bbb;padding:2px 8px;text-align:right} th{background:#eee}")  # fmt: skip
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{style}</style></head><body><h3>{html.escape(title)}</h3><table>\n<tr>{head}</tr>\n{body}\n"
            "</table></body></html>\n")  # fmt: skip
