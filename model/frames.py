"""A set's tables: its runs (a row per run, every metric) and its event log, as pandas frames.

Both drivers, the environments and the tooling read a set's results through these, so that a
column is named and typed in one place (``model.metrics``, ``model.state.EVENT_COLUMNS``).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from swarm_forage.model.metrics import METRICS
from swarm_forage.model.state import EVENT_COLUMNS, EVENT_KINDS


def runs_frame(metrics: np.ndarray, first_run: int) -> pd.DataFrame:
    """Rows of metrics (``model.metrics`` order) as a table: ``run`` (1-based), then each."""
    columns = {"run": np.arange(first_run, first_run + len(metrics), dtype=np.int64)}
    for k, metric in enumerate(METRICS):
        values = metrics[:, k]
        columns[metric.name] = values.astype(np.int64) if metric.integer else values
    return pd.DataFrame(columns)


def events_frame(rows: np.ndarray) -> pd.DataFrame:
    """Rows of the event log as a table: ``model.state.EVENT_COLUMNS``, kinds by name."""
    frame = pd.DataFrame(rows, columns=list(EVENT_COLUMNS))
    frame["kind"] = pd.Categorical.from_codes(frame["kind"], categories=list(EVENT_KINDS))
    return frame
