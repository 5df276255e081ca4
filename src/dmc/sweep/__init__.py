"""What-if sweeps: a grid of scenarios solved on a Dask cluster (``dmc sweep``).

``SweepSpec`` (``spec``) says what to solve, ``rows`` solves a batch of rows on a worker,
``store`` keeps RESULTS.parquet resumable, ``engine`` runs it all on Dask, ``maps`` draws the
feasibility maps.
"""

from dmc.sweep.engine import SweepSummary, connect_scheduler, run_sweep
from dmc.sweep.spec import SweepSpec

__all__ = ["SweepSpec", "SweepSummary", "connect_scheduler", "run_sweep"]
