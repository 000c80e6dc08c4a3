"""The escaping helper: untrusted text shows as itself in Markdown (raw HTML on) and in HTML."""

from __future__ import annotations

import html
from html.parser import HTMLParser

from hypothesis import given
from hypothesis import strategies as st
from markdown_it import MarkdownIt

from inspector.views.safe_text import escape, escape_cell

PAYLOADS = [
    'x` <iframe srcdoc="<script>window.__pwned=1</script>"></iframe> `y',
    '<meta http-equiv="refresh" content="0;url=https://example.com">',
    "<style>button{display:none}</style>",
    "<img src=x onerror=alert(1)>",
    "**bold** _it_ [link](javascript:alert(1)) ![i](x) | a | b |",
    "# heading\n\n- list\n> quote\n    code",
    "&lt;script&gt; &amp; \\` `",
    "    indented",
    "abc\u202edcba",
]

_BIDI = "\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069\u200e\u200f"
# CommonMark with raw HTML allowed and tables, as viser's renderer (react-markdown + GFM + raw).
_MD = MarkdownIt("commonmark", {"html": True}).enable("table")


class _Collect(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[str] = []
        self.text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list) -> None:
        self.tags.append(tag)

    def handle_data(self, data: str) -> None:
        self.text.append(data)


def _render(markdown: str) -> _Collect:
    c = _Collect()
    c.feed(_MD.render(markdown))
    return c


def _shown(s: str) -> str:
    """What a reader should see: controls as spaces, direction overrides as U+FFFD."""
    out = "".join(" " if ord(ch) < 32 or ord(ch) == 127 else ch for ch in s)
    return "".join(
        "\ufffd"
        if ch in "\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069\u200e\u200f"
        else ch
        for ch in out
    )


def test_payloads_render_as_text_only() -> None:
    for p in PAYLOADS:
        got = _render(f"**Item 3** · sequence {escape(p)} · frames 1–2")
        assert got.tags == ["p", "strong"], (p, got.tags)
        assert _shown(p) in "".join(got.text), p


def test_a_table_cell_stays_one_cell() -> None:
    md = "| name | frames |\n|---|---|\n| " + escape_cell("a | b | c") + " | 3 |"
    html_out = _MD.render(md)
    assert html_out.count("<td>") == 2 and "a | b | c" in html.unescape(html_out)
    assert escape_cell("") == "–"


@given(st.text(max_size=200))
def test_any_text_renders_as_itself(s: str) -> None:
    got = _render("Name: " + escape(s))
    assert set(got.tags) <= {"p"}
    assert "".join(got.text).strip() == ("Name: " + _shown(s)).strip()


@given(st.text(max_size=200))
def test_html_context_round_trips(s: str) -> None:
    e = escape(s, max_chars=None)
    assert not set(e) & set("<>\"'`") and html.unescape(e) == _shown(s)


def test_long_text_is_cut() -> None:
    assert escape("a" * 5000, max_chars=10) == "a" * 10 + "…"
