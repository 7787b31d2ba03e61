"""The README's table of ids, written from the records: ``python -m cropnav_gym.envs.id_docs
README.md`` rewrites the table between its markers; ``tests/test_docs.py`` checks it is current."""

from __future__ import annotations

import sys
from pathlib import Path

from cropnav_gym.envs.registration import id_table

#: The markers between which a markdown file holds :func:`id_table` (the README).
ID_TABLE_MARKERS = ("<!-- ids:start -->\n", "<!-- ids:end -->")


def with_id_table(text: str) -> str:
    """``text`` with the table between its :data:`ID_TABLE_MARKERS` replaced by
    :func:`~cropnav_gym.envs.registration.id_table`; ValueError without the markers."""
    start, end = ID_TABLE_MARKERS
    if start not in text or end not in text:
        raise ValueError(f"no id table markers ({start.strip()} ... {end}) in the text")
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    return head + start + id_table() + end + tail


def main(paths: list[str]) -> int:
    """Rewrite the id table of each markdown file named."""
    for name in paths:
        path = Path(name)
        path.write_text(with_id_table(path.read_text(encoding="utf-8")), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
