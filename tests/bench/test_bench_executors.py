"""Executors on the real sim: the same records in-process, with --jobs 2 and on Ray (a local
cluster started here); a killed driver or worker loses nothing; transfer models are learnt once."""
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from bench_setup import TASKS, assert_same_record, by_key, tiny_profile, transfer_profile

from vilc_tasks.bench.driver import run_benchmark
from vilc_tasks.bench.executors import LocalExecutor
from vilc_tasks.bench.jobs import ENTRY
from vilc_tasks.bench.records import RESULTS_FILE
from vilc_tasks.bench.transfer import model_path

HERE = Path(__file__).resolve().parent


def file_records(out: Path) -> dict:
    """Records of a results file, checking that every line is complete and every entry appears once."""
    text = (out / RESULTS_FILE).read_text()
    assert text.endswith("\n")
    return by_key(json.loads(line) for line in text.splitlines())


def assert_same(records: dict, reference: dict) -> None:
    assert records.keys() == reference.keys()
    for key, record in records.items():
        assert record["status"] == "ok", (key, record.get("error"))
        assert_same_record(record, reference[key])


def test_in_process_jobs_2_and_ray_give_identical_records(reference, tmp_path) -> None:
    pytest.importorskip("ray")
    ops = [r for r in reference.values() if r["agent"] in ("sac", "pets")]
    assert ops and all(r["samples"] > 0 for r in ops)  # the learners really trained
    assert len({r["return_mean"] for r in reference.values()}) > 10  # seeds and agents differ
    for executor in ("local", "ray"):
        out = tmp_path / executor
        summary = run_benchmark(tiny_profile(), out, executor=executor, jobs=2, progress=False,
                                log=lambda m: None)
        assert summary.executor == executor and summary.ran == 20 and not summary.failed
        records = file_records(out)
        assert_same(records, reference)
        assert {r["executor"] for r in records.values()} == {executor}
        assert all(r["host"] for r in records.values())
    assert {r["executor"] for r in reference.values()} == {"inprocess"}


DRIVER = """
import sys
sys.path.insert(0, {here!r})
from bench_setup import tiny_profile
from vilc_tasks.bench.driver import run_benchmark
run_benchmark(tiny_profile(agents={agents!r}), sys.argv[1], jobs=2, progress=False)
"""


def _children(pid: int) -> list:
    try:
        return [int(p) for p in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def test_killed_driver_reruns_to_the_same_file(reference, tmp_path) -> None:
    agents = ("stiff", "pets")
    out = tmp_path / "run"
    script = DRIVER.format(here=str(HERE), agents=agents)
    proc = subprocess.Popen([sys.executable, "-c", script, str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    results, k = out / RESULTS_FILE, 3
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if results.exists() and len(results.read_text().splitlines()) >= k:
            break
        time.sleep(0.05)
    workers = _children(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = len(results.read_text().splitlines())
    assert k <= done < 8, "the driver should be killed mid-run"
    assert workers
    deadline = time.monotonic() + 10
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(w) for w in workers), "workers must not outlive their driver"

    summary = run_benchmark(tiny_profile(agents=agents), out, jobs=2, progress=False, log=lambda m: None)
    assert summary.resumed == done and summary.ran == 8 - done
    assert_same(file_records(out), {key: r for key, r in reference.items() if key[0] in agents})
    assert not list((out / "checkpoints").iterdir())


def test_killed_worker_is_retried_then_recorded_as_failed(reference, tmp_path) -> None:
    """SIGKILL the worker of one entry once (retried, same record) and of another on both of
    its attempts (recorded as failed with the reason); the run completes, each entry once."""
    profile = tiny_profile(agents=("stiff", "pets"))
    once, twice = ("pets", "vilc/FallingObject-v0", 0), ("pets", "vilc/Push-v0", 1)
    kills = {once: 1, twice: 2}
    submitted: dict = {}

    def on_submit(executor, job) -> None:
        key = (job.agent, job.task, job.seed)
        submitted[key] = submitted.get(key, 0) + 1
        if job.kind == ENTRY and submitted[key] <= kills.get(key, 0):
            pid = next(p for p, j in executor.worker_pids.items() if j is job)
            threading.Timer(0.5, os.kill, (pid, signal.SIGKILL)).start()

    log: list = []
    summary = run_benchmark(profile, tmp_path, executor=LocalExecutor(2, max_retries=1), on_submit=on_submit,
                            progress=False, log=log.append)
    assert summary.retried == 2 and submitted[once] == 2 and submitted[twice] == 2
    records = file_records(tmp_path)
    assert len(records) == 8
    assert records[once]["attempts"] == 2
    assert_same_record(records[once], reference[once])
    failed = records.pop(twice)
    assert failed["status"] == "error" and failed["stage"] == "worker"
    assert "died 2 time(s)" in failed["error"] and "signal 9" in failed["error"]
    assert summary.failed == [(*twice, failed["error"])]
    assert_same({k: r for k, r in records.items() if k != once}, {k: reference[k] for k in records if k != once})
    assert any(m.startswith("retry") and "pets | vilc/Push-v0 | seed 1" in m for m in log)
    assert any(m.startswith("FAILED") and "died" in m for m in log)


def test_transfer_under_ray_learns_each_source_model_once(tmp_path) -> None:
    pytest.importorskip("ray")
    models = tmp_path / "models"
    at_submit: dict = {}

    def on_submit(executor, job) -> None:
        if job.agent == "mpvic" and job.kind == ENTRY:
            path = model_path("mpvic", job.seed, models)
            assert path.exists(), f"{job.label} started before its source model"
            at_submit[job.key] = path.stat().st_mtime_ns

    log: list = []
    summary = run_benchmark(transfer_profile(), tmp_path, executor="ray", jobs=2, on_submit=on_submit,
                            progress=False, log=log.append)
    assert summary.ran == 4 and not summary.failed
    learnt = [m for m in log if m.startswith("done") and "(source model)" in m]
    assert len(learnt) == 2 and {"seed 0" in m for m in learnt} == {True, False}
    assert sorted(p.name for p in models.glob("*.npz")) == ["mpvic-seed0.npz", "mpvic-seed1.npz"]
    assert len(at_submit) == 4
    for (_, _, _, seed), mtime in at_submit.items():  # no entry wrote the file again
        assert model_path("mpvic", seed, models).stat().st_mtime_ns == mtime
    records = [r for r in file_records(tmp_path).values() if r["agent"] == "mpvic"]
    assert len(records) == 4
    for r in records:
        assert r["status"] == "ok" and r["samples"] == 0 and r["source_samples"] == 40
        assert r["trained_on"] == "vilc/CartesianCompliance-v0" and r["executor"] == "ray"

    log.clear()
    again = run_benchmark(transfer_profile(), tmp_path, executor="ray", jobs=2, progress=False, log=log.append)
    assert again.ran == 0 and again.resumed == 4 and not any("source model" in m for m in log)


def test_estimate_calibrates_here_and_schedules_on_workers() -> None:
    from vilc_tasks.bench.estimate import estimate, format_estimate

    est = estimate(tiny_profile(agents=("stiff", "pets")), progress=False, log=lambda m: None)
    assert len(est.entry_s) == 8 and set(est.tasks) == set(TASKS)
    for cost in est.tasks.values():
        assert cost.episode_steps == 20 and 0 < cost.step_s < 1
    pets = est.agents["pets"]
    assert pets.samples == 20 and pets.act_s > 0 and pets.train_s_per_sample >= pets.act_s
    assert pets.fit_s_per_transition > 0  # its one fit, counted apart from the per-sample cost
    hours = est.process_hours()
    assert set(hours) == {(a, t) for a in ("stiff", "pets") for t in est.tasks}
    assert hours[("pets", "vilc/Push-v0")] > hours[("stiff", "vilc/Push-v0")] > 0
    total = sum(est.entry_s.values())
    assert est.wall_s(1) == pytest.approx(total)
    assert max(est.entry_s.values()) <= est.wall_s(2) < 0.75 * total
    text = format_estimate(est, 2)
    assert "profile tiny: 8 entries (8 applicable, 0 not)" in text
    assert "| pets |" in text and "wall time at 2 worker(s)" in text


def test_ray_storage_probe_names_the_nodes_that_do_not_answer_in_time(tmp_path) -> None:
    pytest.importorskip("ray")
    from vilc_tasks.bench.executors import ExecutorError, RayExecutor

    with pytest.raises(ExecutorError, match="probe_timeout_s must be"):
        RayExecutor(num_cpus=1, probe_timeout_s=-1)
    executor = RayExecutor(num_cpus=1, probe_timeout_s=0)  # no worker answers in no time
    try:
        with pytest.raises(ExecutorError,
                           match=r"1 of 1 Ray node\(s\) \(.+\) did not answer the storage probe within 0 s"):
            executor.check_storage(tmp_path)
        assert not list(tmp_path.glob(".storage-probe-*"))  # the token is removed
    finally:
        executor.close()
