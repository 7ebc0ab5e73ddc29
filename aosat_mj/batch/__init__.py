"""Batch runs and Monte Carlo sweeps: ``aosat-mj batch SWEEP --out DIR``.

A sweep is one base scenario flown many times, over a grid of fixed values
and random draws of dispersed ones; every run is one ``aosat-mj run`` command,
stored with its result, so any run can be reproduced alone, bit for bit.

- ``aosat_mj.batch.sweep``: the sweep file, its checks, and its expansion
  into runs (``load_sweep``, ``RunSpec``, the seeds);
- ``aosat_mj.batch.execution``: flying the runs on a process pool or a Dask
  cluster, failures and resume (``run_batch``);
- ``aosat_mj.batch.runners``: what a worker runs, one run (``run_one``) or a task
  of many as one batch of worlds (``run_worlds``, ``--engine batch``);
- ``aosat_mj.batch.executors``: the process pool and the Dask client, with the
  scheduler watched for a silent or lost connection;
- ``aosat_mj.batch.results``: what a batch folder holds, the run documents
  (with their checksums) and ``results.parquet``, read the same way by
  ``aosat-mj report``;
- ``aosat_mj.batch.lifeline``: the local pool's processes die with the batch.
"""

from aosat_mj.batch.execution import batch_line, run_batch
from aosat_mj.batch.runners import run_one
from aosat_mj.batch.results import (STATUSES, flatten_summary, read_run, read_runs, results_table, run_name,
                                    write_results)
from aosat_mj.batch.sweep import (RunSpec, Sweep, builtin_sweeps, canonical_json, load_sweep, run_seed,
                                  sweeps_dir, toml_literal)

__all__ = ["STATUSES", "RunSpec", "Sweep", "batch_line", "builtin_sweeps",
           "canonical_json", "flatten_summary", "load_sweep", "read_run", "read_runs", "results_table",
           "run_batch", "run_name", "run_one", "run_seed", "sweeps_dir", "toml_literal", "write_results"]
