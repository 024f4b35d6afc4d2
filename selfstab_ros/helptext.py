"""Plain-text help from docstrings: what ``--help`` of a command or a node executable prints.

Docstrings here use reST literals and roles (````x````, ``:mod:`a.b```) and Markdown code
spans; a terminal shows them as noise. :func:`plain` keeps the words and drops the markup.
Pure: no rclpy.
"""
from __future__ import annotations

import re

_ROLE = re.compile(r':(?:mod|func|class|meth|data|attr|obj|exc|ref|doc|py:\w+):`~?([^`]+)`')
_LITERAL = re.compile(r'``([^`]+)``')
_CODE = re.compile(r'`([^`]+)`')


def plain(text: str | None, paragraphs: int = 0) -> str:
    """Return ``text`` without reST/Markdown markup; ``paragraphs`` > 0 keeps only the first ones.

    A role's target keeps its last dotted part when written ``~a.b.c`` (as Sphinx shows it),
    else the whole name.
    """
    out = text or ''
    if paragraphs > 0:
        out = '\n\n'.join(out.strip().split('\n\n')[:paragraphs])

    def role(match: re.Match[str]) -> str:
        whole = match.group(0)
        name = match.group(1)
        return name.rsplit('.', 1)[-1] if '`~' in whole else name

    out = _ROLE.sub(role, out)
    out = _LITERAL.sub(r'\1', out)
    return _CODE.sub(r'\1', out).strip()
