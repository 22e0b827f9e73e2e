"""Parameter sweeps: the file format (:mod:`.spec`, :mod:`.parse`), one case (:mod:`.case`),
the results store (:mod:`.store`), the dask runner (:mod:`.run`) and tables (:mod:`.tables`)."""

from derod.sweep.case import run_case
from derod.sweep.parse import load_sweep, sweep_from_dict
from derod.sweep.run import SweepSummary, run_sweep
from derod.sweep.spec import BLAS_ENV, Case, StabilityOptions, SweepError, SweepSpec
from derod.sweep.store import latest_records, read_results
from derod.sweep.tables import flatten_record, lookup, plot_results, write_csv

__all__ = [
    "BLAS_ENV", "Case", "StabilityOptions", "SweepError", "SweepSpec", "SweepSummary",
    "flatten_record", "latest_records", "load_sweep", "lookup", "plot_results", "read_results",
    "run_case", "run_sweep", "sweep_from_dict", "write_csv",
]
