"""`benchmarks/clustering_experiment.py --resume` reuses only the reports of whole runs."""

from __future__ import annotations

from tests.helpers import benchmark_script


def test_a_run_cut_short_is_run_again_and_a_whole_one_is_kept() -> None:
    finished = benchmark_script("clustering_experiment").finished
    assert finished({"clustered": True, "sim_time_s": 534.0, "interrupted": False}, 3600)
    assert finished({"clustered": False, "sim_time_s": 3600.0, "interrupted": False}, 3600)
    # A killed experiment's demo still writes its report, at the time it was stopped.
    assert not finished({"clustered": False, "sim_time_s": 642.7, "interrupted": True}, 3600)
    # Reports from before the field: a failure short of the limit was cut short.
    assert not finished({"clustered": False, "sim_time_s": 642.7}, 3600)
    assert finished({"clustered": False, "sim_time_s": 3600.0}, 3600)
