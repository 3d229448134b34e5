"""Parameter studies: sweep files, seeded chunks, Parquet storage, local or Dask execution.

``dualarm sweep SWEEP.toml --out DIR [--workers N | --scheduler ADDRESS] [--fresh]``; the API is
:func:`load_sweep` then :func:`run_sweep`, and :func:`summarise` for the comparison tables.
"""

from dualarm.sweep.engine import SweepError, SweepResult, compute_chunk, run_sweep
from dualarm.sweep.spec import SweepSpec, load_sweep, parse_sweep, sweep_hash

__all__ = ["SweepError", "SweepResult", "SweepSpec", "compute_chunk", "load_sweep",
           "parse_sweep", "run_sweep", "sweep_hash"]
