"""The documentation site builds with warnings as errors, and every relative link of the
README and the docs pages leads somewhere.

The build is the one CI publishes: ``python -m sphinx -W --keep-going -b html docs OUT`` with
the ``docs`` extra (docs/conf.py: MyST pages, the API reference from every module's
docstrings). Links to files outside docs/ are not pages of the site, so Sphinx does not check
them; ``test_every_relative_link_resolves`` checks every link of every page itself, a file and,
where the link names one, a heading's anchor as GitHub and MyST spell it.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: [s] the most the build may take. It needs about 75 s of CPU (autodoc of every module, most
#: of it): a minute and a half on a free 2-core machine, five minutes on a loaded one.
TIMEOUT = 600
GENERATED = {"api", "_build"}  # docs/ folders the build writes


def site_pages() -> list[Path]:
    """Every Markdown page of the site: those under docs/ but the generated ones."""
    found = []
    for page in sorted((ROOT / "docs").rglob("*.md")):
        if not GENERATED & set(page.relative_to(ROOT / "docs").parts):
            found.append(page)
    return found


def pages() -> list[Path]:
    """The site's pages, README.md, CHANGELOG.md and the READMEs of the repository's folders."""
    folders = ("agents", "training", "references")
    readmes = [page for folder in folders for page in sorted((ROOT / folder).rglob("README.md"))]
    return [ROOT / "README.md", ROOT / "CHANGELOG.md", *readmes, *site_pages()]


@pytest.mark.slow
def test_the_site_builds_with_warnings_as_errors(tmp_path: Path) -> None:
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    # -j auto: the API pages read and write in parallel, one process per core
    command = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-j", "auto"]
    command += ["-b", "html"]
    command += ["-d", str(tmp_path / "doctrees"), str(ROOT / "docs"), str(tmp_path / "html")]
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=TIMEOUT)
    assert done.returncode == 0, f"sphinx -W failed:\n{done.stderr[-6000:]}"
    html = tmp_path / "html"
    built = {page.relative_to(ROOT / "docs").with_suffix(".html") for page in site_pages()}
    assert [page for page in built if not (html / page).is_file()] == []
    # the API reference reached the package's modules: the env's class, wherever it lives, and
    # its docstring's Markdown tables (docs/conf.py shows them as literal blocks)
    import gymnasium as gym

    import cropnav_gym  # noqa: F401  (registers the ids)

    module, name = str(gym.spec("CropNav-v0").entry_point).split(":")
    page = (html / "api" / f"{module}.html").read_text(encoding="utf-8")
    assert f'id="{module}.{name}"' in page
    assert "Observation Space" in page and "| ``lidar`` |" in page


FENCE = re.compile(r"^\s*(```|~~~)")
LINK = re.compile(r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HEADING = re.compile(r"^(#{1,6})\s+(.+?)\s*#*\s*$")


def prose(text: str, *, code: bool = False) -> list[tuple[int, str]]:
    """The lines of a Markdown text outside fenced blocks, (number, line); inline code removed
    unless ``code``."""
    out, fenced = [], False
    for number, line in enumerate(text.splitlines(), start=1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            out.append((number, line if code else re.sub(r"`[^`]*`", "", line)))
    return out


def slug(heading: str) -> str:
    """A heading's anchor as GitHub (and MyST's ``myst_heading_anchors``) spell it."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link's text only
    text = re.sub(r"[`*_]", "", text).strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(page: Path) -> set[str]:
    """Every heading anchor of ``page``, repeated headings numbered as GitHub numbers them."""
    seen: dict[str, int] = {}
    found = set()
    for _, line in prose(page.read_text(encoding="utf-8"), code=True):
        match = HEADING.match(line)
        if match:
            base = slug(match[2])
            count = seen.get(base, 0)
            seen[base] = count + 1
            found.add(base if count == 0 else f"{base}-{count}")
    return found


def relative_links() -> list[tuple[str, Path, str]]:
    """Every relative link of the pages: (where, the page, the target as written)."""
    links = []
    for page in pages():
        for number, line in prose(page.read_text(encoding="utf-8")):
            for target in LINK.findall(line):
                if not re.match(r"^[a-z][a-z0-9+.-]*:", target):  # http:, mailto: ...
                    links.append((f"{page.relative_to(ROOT)}:{number}", page, target))
    return links


def broken(page: Path, target: str) -> str | None:
    """Why ``target``, a relative link of ``page``, leads nowhere; None where it resolves."""
    path, _, anchor = unquote(target).partition("#")
    linked = (page.parent / path).resolve() if path else page
    if not linked.exists():
        return f"no file {path}"
    if linked != ROOT and ROOT not in linked.parents:
        return "leaves the repository"
    if anchor and linked.suffix != ".md":
        return f"an anchor into {linked.name}, which is not a page"
    if anchor and anchor not in anchors(linked):
        return f"{linked.name} has no heading #{anchor}"
    return None


def test_every_relative_link_resolves() -> None:
    links = relative_links()
    assert len(links) >= 50  # the pages do link to each other: the parser found them
    failures = [
        f"{where}: {target}: {why}"
        for where, page, target in links
        if (why := broken(page, target))
    ]
    assert failures == [], "\n".join(failures)


def test_the_link_check_catches_a_broken_link() -> None:
    readme = ROOT / "README.md"
    assert broken(readme, "docs/experiments.md#seeds") is None
    assert broken(readme, "docs/experiments.md#no-such-heading") is not None
    assert broken(readme, "docs/no_such_page.md") is not None
