"""A landing that costs nothing, for benchmarks/cluster_paper.py: one real landing's stored row,
replayed for each point (uploaded to the Dask workers, so it imports nothing of the benchmarks)."""

import json
import os
import tempfile
from pathlib import Path

ROW_FILE = Path(os.environ.get("RLV_REPLAY_ROW", Path(tempfile.gettempdir()) / "rlv-cluster-paper-row.json"))


def replay_landing(raw_config: dict, point: dict, conditions: list) -> list:
    row = json.loads(ROW_FILE.read_text())
    return [{**row, **point, "condition": conditions[0]}]
