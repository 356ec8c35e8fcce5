#!/usr/bin/env python3
"""Fault campaigns on Dask distributed: run, report, fit thresholds.

    scripts/campaign.py run CAMPAIGN.yaml --out DIR [--workers N] [--scheduler ADDRESS]
        [--retry-failed] [--limit N] [--quiet]
    scripts/campaign.py report DIR
    scripts/campaign.py fit DIR [--budget ALARMS_PER_HOUR] [--out FILE.yaml]
    scripts/campaign.py fit --bags BAGDIR [BAGDIR ...] [--faults DIR] [--budget ...]

run: every run of the campaign in-process (the loop of scripts/simulate.py) on a Dask
LocalCluster of one single-threaded process per core, or on the cluster of --scheduler; rows
go to DIR/campaign.sqlite as tasks finish; run again to resume (finished runs are skipped).
report: DIR/report/*.png and DIR/report/summary.md. fit: d0 and debounce for a false-alarm
budget from the healthy runs of DIR (or from recorded bags of healthy drives), the detection
they leave on DIR's fault runs; writes a diagnosis parameter file (keyed /**:). The code lives in
fourwia_eval.campaign. Bad options: one-line error, exit status 2.
"""

import sys

from _srcpath import add_source_paths


def _bag_blocks(bag: str) -> list:
    """Healthy-block fit data of a recorded bag (fourwia_bringup.calibration)."""
    from fourwia_bringup.calibration import bag_blocks

    return bag_blocks(bag)


if __name__ == '__main__':
    add_source_paths(prefer_source=True)
    from fourwia_eval.campaign.cli import main
    sys.exit(main(bag_blocks=_bag_blocks))
