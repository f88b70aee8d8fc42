"""A griffe extension: the reStructuredText of auvtrack's docstrings read as Markdown.

The docstrings are prose with reST inline markup; mkdocstrings renders Markdown. This turns
``double backticks`` and Sphinx roles (:func:`name`) into code spans, literal blocks (a
paragraph ending in ``::`` and the indented block after it) into fenced code, and
definition lists (a line, then a more indented block right below it) into Markdown
definition lists (the ``def_list`` extension). Nothing else is changed.
"""
from __future__ import annotations

import re

import griffe

ROLE = re.compile(r":(?:func|class|data|meth|mod|attr|obj|exc):`~?([^`]+)`")
LITERAL = re.compile(r"``([^`]+?)``")
ITEM = re.compile(r"^\s*(?:[-*+]|\d+\.)\s")


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip(" "))


def _block(lines: list[str], start: int, base: int) -> int:
    """The end of the block of lines after ``start`` indented more than ``base`` (blank
    lines inside it included)."""
    end = start
    i = start
    while i < len(lines):
        if lines[i].strip() == "":
            i += 1
            continue
        if _indent(lines[i]) <= base:
            break
        i += 1
        end = i
    return end


def _dedent(lines: list[str]) -> list[str]:
    width = min((_indent(ln) for ln in lines if ln.strip()), default=0)
    return [ln[width:] for ln in lines]


def convert(lines: list[str]) -> list[str]:
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        stripped = line.strip()
        if stripped.endswith("::"):  # a literal block follows
            text = line.rstrip()[:-2].rstrip()
            if text.strip():
                out.append(text + ":")
            end = _block(lines, i + 1, _indent(line))
            body = _dedent([ln for ln in lines[i + 1:end]])
            while body and not body[0].strip():
                body.pop(0)
            out += ["", "```text", *body, "```", ""]
            i = end
            continue
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        if stripped and nxt.strip() and _indent(nxt) > _indent(line) \
                and not ITEM.match(line) and not ITEM.match(nxt):
            end = _block(lines, i + 1, _indent(line))
            body = convert(_dedent(lines[i + 1:end]))
            if out and out[-1].strip():
                out.append("")
            pad = " " * _indent(line)
            out.append(line)
            out.append(pad + ":   " + body[0])
            out += [(pad + "    " + b) if b.strip() else "" for b in body[1:]]
            out.append("")
            i = end
            continue
        out.append(line)
        i += 1
    return out


def rst_to_markdown(text: str) -> str:
    text = ROLE.sub(r"``\1``", text)
    out, fenced = [], False
    for line in convert(text.split("\n")):
        if line.strip().startswith("```"):
            fenced = not fenced
        out.append(line if fenced else LITERAL.sub(r"`\1`", line))
    return "\n".join(out)


class ReSTDocstrings(griffe.Extension):
    def on_instance(self, *, node, obj, agent, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = rst_to_markdown(obj.docstring.value)
