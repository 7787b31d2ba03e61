"""A suite's current results as one documentation page, written by the command that made them.

``cropnav experiment SUITE --results-page docs/results/SUITE.md`` writes, beside its results
folder, a Markdown page with the suite's summary table and paired comparisons under a header
that says where they came from: the command, the date, the git commit, the machine, the seeds
and the dependency versions (``cropnav serpentine --results-page`` writes the main job's page
the same way). The pages under ``docs/results/`` are only ever written this way,
so a rerun replaces a page whole and git keeps its history.
"""

from __future__ import annotations

from typing import Any

#: What each suite's page is called.
TITLES = {
    "serpentine": "The main job: one serpentine run",
    "paper": "Table I: the paper's protocols",
    "stress": "Stress: the serpentine protocols on every scenario",
    "learned": "Learned agents beside their baselines",
    "sensitivity": "Sensitivity: the stack with each realism parameter halved and doubled",
    "rules": "The rules beyond the paper, each alone",
}


def _commit(provenance: dict[str, Any]) -> str:
    git = provenance.get("git")
    if not git:
        return "not a git checkout"
    return f"`{git['commit'][:12]}`" + (" with local changes" if git["modified"] else "")


def _machine(provenance: dict[str, Any]) -> str:
    machine = provenance.get("machine") or {}
    parts = [machine.get("system"), machine.get("machine")]
    cpus = machine.get("cpus")
    return ", ".join(str(p) for p in parts if p) + (f", {cpus} CPUs" if cpus else "")


def _seeds(seeds: tuple[int, ...], split: str) -> str:
    if len(seeds) == 1:
        return f"{seeds[0]} ({split})"
    return f"{len(seeds)} per protocol, {seeds[0]}–{seeds[-1]} ({split})"


def provenance_page(
    title: str, provenance: dict[str, Any], body: str, *rows: tuple[str, str]
) -> str:
    """A page titled ``title``: the header table (the command, the date, the commit, the
    machine, then ``rows``, then the dependency versions) above ``body``.

    Args:
        title: The page's heading.
        provenance: :func:`~cropnav_gym.experiments.references.run_provenance`.
        body: The page's Markdown below the header.
        rows: More (key, value) rows of the header, e.g. the seeds.
    """
    versions = ", ".join(f"{k} {v}" for k, v in sorted(provenance.get("versions", {}).items()))
    header = [
        ("command", f"`{provenance.get('command')}`"),
        ("date (UTC)", str(provenance.get("date"))),
        ("commit", _commit(provenance)),
        ("machine", _machine(provenance)),
        *rows,
        ("versions", versions),
    ]
    table = "\n".join(f"| {key} | {value} |" for key, value in header)
    return (
        f"# {title}\n\n"
        "Written by the command below; rerun it to update this page (do not edit it by "
        "hand).\n\n| | |\n|---|---|\n" + table + "\n\n" + body.strip() + "\n"
    )


def results_page(
    suite: str,
    seeds: tuple[int, ...],
    split: str,
    body: str,
    provenance: dict[str, Any],
    stack_sha256: str,
) -> str:
    """The page's Markdown.

    Args:
        suite: The suite's name (a key of :data:`TITLES`).
        seeds: The seeds every protocol ran.
        split: The seed split they come from, in words.
        body: The summary table and the paired sections (``table.md`` without its runs).
        provenance: :func:`~cropnav_gym.experiments.references.run_provenance`.
        stack_sha256: The digest of the stack config the stack drivers ran with.
    """
    return provenance_page(
        TITLES.get(suite, suite),
        provenance,
        body,
        ("seeds", _seeds(seeds, split)),
        ("stack config", f"sha256 `{stack_sha256[:12]}`"),
    )
