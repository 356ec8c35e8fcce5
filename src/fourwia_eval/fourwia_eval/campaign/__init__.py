"""Fault campaigns: thousands of closed-loop runs on Dask distributed, their statistics and the
threshold fit (issue 14).

* :mod:`.spec`: campaign YAML files -> runs (axes as lists or seeded distributions);
* :mod:`.worker`: the task a Dask worker runs (in-process closed loop -> one store row per run);
* :mod:`.traces`: the per-run numbers the threshold fit needs;
* :mod:`.store`: the SQLite store (one row per run; why SQLite: see there);
* :mod:`.engine`: the Dask client, resume, progress;
* :mod:`.stats`: binomial and Poisson intervals, the tail fit;
* :mod:`.report`: tables and plots of a campaign directory;
* :mod:`.fit`: d0 and debounce from healthy data for a false-alarm budget, and the parameter
  file diagnosis_node loads.

Front end: ``scripts/campaign.py run | report | fit``.
"""
