"""Task states are named (pipeline/states.py) and written to datasets as the integers and CF flag
meanings they always had, so stored datasets and user code reading task_status keep their meaning."""

import numpy as np
import xarray as xr

from chainshear.pipeline import load_study, run_study
from chainshear.pipeline.states import FLAG_MEANINGS, FLAG_VALUES, Stored, TaskState
from tests.pipeline.conftest import write_study


def test_the_states_keep_their_integers_and_flag_meanings():
    assert [(s.name, int(s)) for s in TaskState] == [("FAILED", -1), ("MISSING", 0), ("DONE", 1), ("NOT_NEEDED", 2)]
    assert FLAG_MEANINGS == "failed missing done not_needed"
    assert FLAG_VALUES.tolist() == [-1, 0, 1, 2] and FLAG_VALUES.dtype == np.int8
    assert [s.value for s in Stored] == ["done", "failed", "partial", "pending"]


def test_a_dataset_says_done_and_failed_with_the_named_states(tmp_path, monkeypatch):
    path = write_study(tmp_path, """
        name = "st"
        [scene]
        n_particles = 64
        [scene.protocol]
        rate = 0.2
        strain = 0.2
        [scene.observables]
        sigma_xy = { every = 0.05 }
        [sweep]
        seed = [0, 1]
        """, "st")
    from chainshear.pipeline import tasks

    real = tasks.run_task

    def flaky(scene, h, *a, **kw):  # the second seed fails
        if scene["seed"] == 1:
            raise RuntimeError("boom")
        return real(scene, h, *a, **kw)

    monkeypatch.setattr(tasks, "run_task", flaky)
    summary = run_study(load_study(path), str(tmp_path / "store"), scheduler="sync", quiet=True, plot=False,
                        log=lambda *a: None)
    assert summary["computed"] == 1 and len(summary["failed"]) == 1
    with xr.open_dataset(summary["dataset"]) as ds:
        assert ds.task_status.values.tolist() == [TaskState.DONE, TaskState.FAILED]
        assert ds.task_status.attrs["flag_meanings"] == FLAG_MEANINGS
        assert ds.attrs["n_done"] == 1 and ds.attrs["n_failed"] == 1 and ds.attrs["complete"] == 0
