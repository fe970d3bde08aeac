"""The leaderboard's executors on the robosuite sim: the tiny profile's in-process reference run."""
import pytest
from bench_setup import by_key, tiny_profile


@pytest.fixture(scope="session")
def reference(tmp_path_factory):
    """The tiny profile run in-process (today's path): records by (agent, task, seed)."""
    from vilc_tasks.bench.driver import run_benchmark
    from vilc_tasks.bench.records import RESULTS_FILE, read_records

    out = tmp_path_factory.mktemp("reference")
    summary = run_benchmark(tiny_profile(), out, progress=False, log=lambda m: None)
    assert summary.ran == 20 and not summary.failed and summary.executor == "inprocess"
    return by_key(read_records(out / RESULTS_FILE))
