"""The breakage table (tests/breakages.py) stays applicable: every entry's text is in its file
exactly once and its tests exist, so that a refactor of a kernel cannot silently turn an entry
into one that breaks nothing (four entries had gone stale that way before this test)."""

import os

import pytest

from tests.breakages import BREAKAGES, ROOT


@pytest.mark.parametrize("entry", BREAKAGES, ids=[e[0] for e in BREAKAGES])
def test_every_breakage_applies_to_the_tree_as_it_is(entry):
    name, area, path, old, new, tests, what = entry
    text = open(os.path.join(ROOT, path)).read()
    assert text.count(old) == 1, f"{name}: its text is in {path} {text.count(old)} times, not once"
    assert old != new
    for t in tests:
        assert os.path.exists(os.path.join(ROOT, t.split("::")[0])), f"{name}: no test file {t}"


def test_the_table_covers_every_area_the_issue_names():
    areas = {e[1] for e in BREAKAGES}
    assert len(BREAKAGES) >= 25 and {"integration", "Lees-Edwards", "neighbour list"} <= areas
