"""The documentation's relative links point at files that exist, and the README lists every command.

Checked: README.md, docs/*.md and systemd/*.md. A link is ``[text](target)`` or ``![alt](target)``
outside code (fenced blocks and inline code spans are skipped); web and mail links are not
followed. A ``#anchor`` into a Markdown file must name one of its headings (GitHub's slugs).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = sorted(
    [ROOT / "README.md", *(ROOT / "docs").glob("*.md"), *(ROOT / "systemd").glob("*.md")]
)
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^ {0,3}(```|~~~).*?^ {0,3}\1", re.S | re.M)
CODE_SPAN = re.compile(r"(`+)(?:(?!\1).)+?\1", re.S)


def prose(text: str) -> str:
    """``text`` without fenced code blocks, indented code blocks and inline code spans."""
    text = FENCE.sub("", text)
    text = "\n".join(line for line in text.splitlines() if not line.startswith("    "))
    return CODE_SPAN.sub("", text)


def links(text: str) -> list[str]:
    """The link targets of Markdown ``text``, outside code."""
    return LINK.findall(prose(text))


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    s = re.sub(r"[`*_]", "", heading.strip().lower())
    s = re.sub(r"[^\w\- ]", "", s)
    return s.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    """The anchors of a Markdown file's headings (``#`` lines outside code)."""
    text = FENCE.sub("", path.read_text(encoding="utf-8"))
    return {slug(m.group(1)) for m in re.finditer(r"^#{1,6}\s+(.+?)\s*#*$", text, re.M)}


def broken(page: Path, root: Path = ROOT) -> list[str]:
    """The relative links of ``page`` that resolve to nothing, each with the reason (paths
    relative to ``root``)."""
    out = []
    for target in links(page.read_text(encoding="utf-8")):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I):  # https:, mailto:, file:
            continue
        path_part, _, anchor = target.partition("#")
        dest = (page.parent / path_part).resolve() if path_part else page
        if not dest.exists():
            out.append(f"{target}: no such file {dest.relative_to(root)}")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            out.append(f"{target}: no heading '{anchor}' in {dest.relative_to(root)}")
    return out


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page: Path) -> None:
    assert broken(page) == []


def test_checker_finds_a_broken_link(tmp_path: Path) -> None:
    (tmp_path / "there.md").write_text("# A heading\n", encoding="utf-8")
    page = tmp_path / "page.md"
    page.write_text(
        "[ok](there.md) [ok](there.md#a-heading) [web](https://example.org/x)\n"
        "[missing](nowhere.md) [bad anchor](there.md#other)\n"
        "`[in code](nowhere.md)`\n```\n[fenced](nowhere.md)\n```\n"
        "1. a list\n   ```sh\n   [fenced in a list](nowhere.md)\n   ```\n",
        encoding="utf-8",
    )
    found = broken(page, root=tmp_path)
    assert [f.split(":")[0] for f in found] == ["nowhere.md", "there.md#other"]


def commands() -> list[str]:
    """Every ``omnihelm`` command, from the modules of ``device/commands/`` (one per command)."""
    base = ROOT / "device" / "commands"
    names = [p.stem for p in base.glob("*.py") if not p.stem.startswith("_")]
    names += [f"eval {p.stem}" for p in (base / "eval").glob("*.py") if not p.stem.startswith("_")]
    return sorted(n.replace("_", "-") for n in names)


def test_readme_lists_every_command() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    rows = [line for line in readme.splitlines() if line.startswith("| `omnihelm ")]
    listed = {re.match(r"\| `omnihelm ((?:eval )?[a-z-]+)", row).group(1) for row in rows}
    assert "eval matching" in commands()
    assert [c for c in commands() if c not in listed] == []


def test_the_docs_show_the_message_catalogue_as_it_is() -> None:
    from device.messages import markdown_table

    assert markdown_table() in (ROOT / "docs" / "speech.md").read_text(encoding="utf-8")
