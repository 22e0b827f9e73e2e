# %% [markdown]
# # A parameter sweep from Python
#
# The same sweeps as `derod sweep FILE.toml`, given as a dict: here three lengths × two
# moments of the conical helix, run serially (`workers=0`); `workers=None` starts a local dask
# cluster with one worker per core. Results are JSON Lines, resumable: run it twice and the
# second run computes nothing.

# %%
from _common import out_dir, size

from derod.sweep import flatten_record, run_sweep, sweep_from_dict

out = out_dir("sweep")
spec = sweep_from_dict({
    "base": "fig1b",
    "set": {"rod.edges": size(200, 60)},
    "vary": {"rod.length": [10.0, 15.0, 20.0][: size(3, 2)], "lancret.M3": [0.04, 0.06]},
}, results=out / "sweep.jsonl")
summary = run_sweep(spec, workers=0, progress=False)
print(f"{summary.total} cases, {summary.skipped} already done")
for rec in summary.records:
    flat = flatten_record(rec)
    print(rec["params"], rec["status"], f"curvature error {flat['errors.curvature']:.2e}")
