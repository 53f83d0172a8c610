"""chainshear pipeline: study files -> dask tasks -> a resumable netCDF store -> xarray datasets.

The pipeline knows nothing of forces: it builds scenes from study files, calls the engine, and
carries the engine's own variable declarations (units, long names) into CF-style datasets.

    from chainshear.pipeline import load_study, run_study
    study = load_study("studies/demo.toml")
    run_study(study, "results")              # computes only what is missing
    import xarray as xr; ds = xr.open_dataset("results/demo.nc")
"""

if __name__ != "chainshear.pipeline":  # the source tree imported as top-level "pipeline" (python started in the repository)
    raise ImportError(f"the chainshear source folder 'pipeline/' was imported as '{__name__}'; install the package "
                      "(pip install -e .) and import chainshear.pipeline (a top-level 'pipeline' would drive a second copy "
                      "of the engine, compiled and cached under the wrong names)")


from .runner import run_study, study_status
from .store import Store
from .study import Study, StudyError, Task, load_study, parse_study

__all__ = ["Store", "Study", "StudyError", "Task", "load_study", "parse_study", "run_study", "study_status"]
