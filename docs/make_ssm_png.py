"""Regenerate docs/ssm/evaluate_1000_rest/ssm.png: the 1000-scenario SSM evaluation's
throughput, with the throughput bound of the same scenarios.

Run from the repository root: ``python docs/make_ssm_png.py``. Reads the committed runs
``docs/ssm/evaluate_1000_rest/ssm.json`` (``elbowroom evaluate --ssm --scenarios 1000
--seed 0``) and ``docs/ssm/bound_1000/ssm_bound.json`` (``elbowroom evaluate
--ssm-bound --scenarios 1000 --seed 0``).
"""

from __future__ import annotations

import json
from pathlib import Path

from elbowroom.viz.ssm_plots import save_ssm_evaluation_figure

DOCS = Path(__file__).resolve().parent / "ssm"
RUN = DOCS / "evaluate_1000_rest" / "ssm.json"
BOUND = DOCS / "bound_1000" / "ssm_bound.json"

if __name__ == "__main__":
    rows = json.loads(RUN.read_text())["rows"]
    bound = json.loads(BOUND.read_text())["rows"]
    print(save_ssm_evaluation_figure(rows, RUN.with_name("ssm.png"), bound_rows=bound))
