"""The results store: nothing moved aside is ever overwritten."""

import os

from chainshear.pipeline import Store


def test_quarantine_never_overwrites_an_earlier_corrupt_file(tmp_path):
    store = Store(str(tmp_path / "s"))
    path = store.task_path("abc")
    moved = []
    for text in ("first", "second", "third"):  # same name, within the same second
        with open(path, "w") as fh:
            fh.write(text)
        moved.append(store.quarantine(path))
    assert len(set(moved)) == 3 and not os.path.exists(path)
    assert [open(m).read() for m in moved] == ["first", "second", "third"]
    assert store.quarantine(path) is None  # nothing there: nothing moved
