"""Many logs at once: ``ismo batch`` on Dask (``dask.distributed``), resumable (docs/fleet.md).

One robot's log is one ``ismo estimate`` call; a fleet's logs are a batch. The batch runs
the single-log commands' own functions (``estimate_from_args``, ``identify_from_args`` of
``ismo.cli``) on Dask workers, so every log's output file holds the same bytes as the
single-log command's, and writes one Parquet summary (:data:`SUMMARY_FILE`) with a row per
log and joint. Dask is the engine: a ``LocalCluster`` by default, or any running cluster
through a ``distributed.Client``; nothing here schedules or queues work itself.

* :func:`run`: the Python API, ``run(logs, task, client=None, **options)``.
* :func:`report`: the fleet's table and figure from a batch's folder.

The batch needs the extra ``batch`` (``pip install ismo[batch]``: dask[distributed],
fsspec, pandas). This package imports none of them, nor the command line, until it runs.
"""

from __future__ import annotations

from ismo.batch.engine import SUMMARY_FILE, TASKS, run
from ismo.batch.summary import read_summary, report

__all__ = ["SUMMARY_FILE", "TASKS", "read_summary", "report", "run"]
