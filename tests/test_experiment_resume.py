"""`benchmarks/clustering_experiment.py --resume` reuses only the reports of whole runs."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

SCRIPT = Path(__file__).parent.parent / "benchmarks" / "clustering_experiment.py"


def experiment() -> ModuleType:
    spec = importlib.util.spec_from_file_location("clustering_experiment", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_run_cut_short_is_run_again_and_a_whole_one_is_kept() -> None:
    finished = experiment().finished
    assert finished({"clustered": True, "sim_time_s": 534.0, "interrupted": False}, 3600)
    assert finished({"clustered": False, "sim_time_s": 3600.0, "interrupted": False}, 3600)
    # A killed experiment's demo still writes its report, at the time it was stopped.
    assert not finished({"clustered": False, "sim_time_s": 642.7, "interrupted": True}, 3600)
    # Reports from before the field: a failure short of the limit was cut short.
    assert not finished({"clustered": False, "sim_time_s": 642.7}, 3600)
    assert finished({"clustered": False, "sim_time_s": 3600.0}, 3600)
