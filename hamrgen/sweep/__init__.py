"""The leg-trajectory exploration (issue 24, docs/sweep.md): the grid (``grid.py``), a trial on
a worker (``trial.py``), the results database (``db.py``), the Dask driver (``engine.py``) and
the figures and report from the database (``report.py``)."""
