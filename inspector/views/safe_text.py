"""Untrusted text made inert for viser's Markdown and for HTML: the one escaping helper.

viser renders Markdown with raw HTML enabled (``rehypeRawDom``: no sanitiser), so a sequence
id, a file name, a model title, a reviewer name or a note written into Markdown as it is can run
a script in the viewer's browser (``<iframe srcdoc=...>``), send the page elsewhere
(``<meta http-equiv=refresh>``) or hide its buttons (``<style>``). Every string that comes from
a file, a database or another user goes through :func:`escape` before it joins any Markdown or
HTML the pages build; Markdown syntax of our own (``**bold**``, tables) stays outside it.

:func:`escape` writes every ASCII punctuation character as a numeric character reference
(``<`` → ``&#60;``, ``*`` → ``&#42;``, a backtick → ``&#96;``). Both CommonMark and HTML decode
a reference to the literal character and never read it as syntax, so the result shows exactly
the original text in either context: no tag, no emphasis, no link, no table cell boundary.
Control characters become spaces (a line break could start a Markdown block) and Unicode
direction overrides become U+FFFD (they could make a name read as another one).

Never put escaped text inside a Markdown code span (backticks): references are not decoded
there, so the reader would see ``&#60;``.
"""

from __future__ import annotations

import string

__all__ = ["escape", "escape_cell"]

_PUNCTUATION = frozenset(string.punctuation)
#: Unicode bidirectional controls (embedding, override, isolate): shown as U+FFFD.
_BIDI = frozenset("\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069\u200e\u200f")
_TABLE = {ord(c): f"&#{ord(c)};" for c in _PUNCTUATION}
_TABLE.update({c: " " for c in range(32)})
_TABLE[127] = " "
_TABLE.update({ord(c): "\ufffd" for c in _BIDI})


def escape(text: object, *, max_chars: int | None = 2000) -> str:
    """``text`` (any object, ``str()``-ed) as inert Markdown / HTML that displays the same.

    Args:
        text: the untrusted value.
        max_chars: longer text is cut to this many characters plus "…" (None: never cut), so
            a hostile or broken file cannot flood the page.

    Returns:
        A string without a raw ASCII punctuation character, control character or leading
        space, safe in Markdown paragraphs, table cells and HTML text or quoted attributes.
    """
    s = str(text)
    if max_chars is not None and len(s) > max_chars:
        s = s[:max_chars] + "…"
    out = s.translate(_TABLE)
    # Leading spaces could indent a Markdown line into a code block.
    stripped = out.lstrip(" ")
    return "&#32;" * (len(out) - len(stripped)) + stripped


def escape_cell(text: object, *, max_chars: int | None = 200) -> str:
    """:func:`escape` for a Markdown table cell (shorter by default; an empty cell shows "–")."""
    out = escape(text, max_chars=max_chars)
    return out if out else "–"
