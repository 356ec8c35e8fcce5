"""The parts of scripts/bench.py: one module per sub-benchmark, each built on the public API.

Every part module has ``run(quick, results) -> dict`` (its figures; ``results`` holds the parts
already run, for baselines), ``rows(figures, results) -> list`` (table rows: name, value,
baseline, ratio) and ``headline(figures) -> dict`` (top-level JSON keys).
"""
