"""Batches: movies found under experiment folders, failures isolated, resume by input hash,
parallel workers equal to the serial run."""

import json
import os
import shutil
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from hullrec.config import ReconstructionConfig
from pipeline.batch import find_movies, process_all
from pipeline.errors import InputError
from pipeline.sim.generate import GenerateOptions, generate_movie

#: lighter per-movie set-up: these tests are about the batch, not the accuracy
FAST = ReconstructionConfig(background_frames=8, hinge_frames=4)


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    root = tmp_path_factory.mktemp("exp")
    movie = root / "day1" / "fly1"
    # a given pulse (no search for the one giving the scenario's deflection)
    generate_movie(movie, GenerateOptions(scenario="pitch-up", frames=32, seed=9,
                                          image_size=(160, 160), mm_per_px=0.05,
                                          pulse_accel=7e3, pre_ms=1.5), progress=False)
    shutil.copytree(movie, root / "day1" / "fly2")
    bad = root / "day2" / "fly3"
    bad.mkdir(parents=True)
    for f in ("calibration.toml", "movie.toml", "xy.avi", "xz.avi", "yz.avi"):
        shutil.copy(movie / f, bad / f)
    (bad / "yz.avi").write_bytes(b"not a video")
    return root


def test_find_movies(experiment, tmp_path, monkeypatch):
    names = [m.name for m in find_movies([experiment])]
    assert names == ["fly1", "fly2", "fly3"]
    with pytest.raises(InputError, match="no movie directories"):
        find_movies([tmp_path])
    # `hullrec process .` inside a movie: the movie has its folder's name, never OUT itself
    monkeypatch.chdir(experiment / "day1" / "fly1")
    assert [m.name for m in find_movies([Path(".")])] == ["fly1"]
    from pipeline.process import recover_outputs

    with pytest.raises(ValueError, match="not a movie's output folder"):
        recover_outputs(Path("."))


@pytest.fixture(scope="module")
def first_run(experiment, tmp_path_factory):
    """The whole experiment processed once, serially: (outcomes by movie, OUT)."""
    out = tmp_path_factory.mktemp("serial")
    return {o.movie.name: o for o in process_all([experiment], out, config=FAST)}, out


@pytest.fixture(scope="module")
def serial(first_run):
    return first_run[1]


@pytest.mark.slow  # (22 s: the default set is kept under 3 minutes)
def test_batch_isolates_failures_and_resumes(experiment, first_run, tmp_path):
    first, done = first_run
    assert first["fly1"].status == "done" and first["fly2"].status == "done"
    assert first["fly3"].status == "failed" and "yz.avi" in first["fly3"].message
    summary = pd.read_csv(done / "batch_summary.csv")
    assert list(summary.status) == ["done", "done", "failed"]
    assert not (done / "fly3").exists()
    # resumed on copies (file times kept), so that the other tests keep the first run
    exp, out = tmp_path / "exp", tmp_path / "out"
    shutil.copytree(experiment, exp)
    shutil.copytree(done, out)
    # a second run skips what is complete and current ...
    again = {o.movie.name: o.status for o in process_all([exp], out, config=FAST)}
    assert again == {"fly1": "skipped", "fly2": "skipped", "fly3": "failed"}
    # ... and redoes a movie whose inputs changed
    movie_toml = exp / "day1" / "fly2" / "movie.toml"
    movie_toml.write_text(movie_toml.read_text() + "\n# edited\n")
    third = {o.movie.name: o.status for o in process_all([exp], out, config=FAST)}
    assert third["fly1"] == "skipped" and third["fly2"] == "done"
    # (a movie whose outputs are incomplete is redone: test_a_missing_report_is_redrawn)


def _same_kinematics(a, b):
    for name in ("fly1", "fly2"):
        pd.testing.assert_frame_equal(pd.read_csv(a / name / "kinematics.csv"),
                                      pd.read_csv(b / name / "kinematics.csv"))


@pytest.mark.slow
def test_workers_give_the_serial_results(experiment, serial, tmp_path):
    parallel = tmp_path / "parallel"
    outcomes = process_all([experiment / "day1"], parallel, workers=2, config=FAST)
    assert [o.status for o in outcomes] == ["done", "done"]
    _same_kinematics(serial, parallel)
    assert os.path.exists(parallel / "batch_summary.csv")


def _pool_workers() -> list[int]:
    """Process ids of this process's spawned pool workers (from /proc)."""
    me, found = os.getpid(), []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmd = (d / "cmdline").read_bytes()
        except (OSError, IndexError, ValueError):
            continue
        if ppid == me and b"spawn_main" in cmd:
            found.append(int(d.name))
    return found


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_a_dying_worker_fails_no_other_movie(experiment, serial, tmp_path):
    """A worker killed mid-batch breaks the pool; the movies it took down run again."""
    import signal
    import threading
    import time

    out = tmp_path / "killed"
    result = {}
    run = threading.Thread(target=lambda: result.update(outcomes=process_all(
        [experiment / "day1"], out, workers=2, config=FAST)))
    run.start()
    deadline = time.monotonic() + 60
    while not _pool_workers() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)  # both movies under way
    victims = _pool_workers()
    assert victims, "no pool worker seen"
    os.kill(victims[0], signal.SIGKILL)
    run.join(timeout=600)
    assert [o.status for o in result["outcomes"]] == ["done", "done"]
    _same_kinematics(serial, out)


def test_batch_writes_analysis_reports_and_experiment_summary(serial):
    for name in ("fly1", "fly2"):
        d = serial / name
        assert (d / "report.png").stat().st_size > 10_000
        s = json.loads((d / "summary.json").read_text())
        # 4 ms of movie: too few wingbeats for the analysis, which says so
        assert s["controller"] is None and "wingbeats" in s["controller_reason"]
    table = pd.read_csv(serial / "experiment_summary.csv")
    assert list(table.movie) == ["fly1", "fly2", "mean", "sd"]
    assert (serial / "experiment_summary.png").exists()


@pytest.mark.slow
def test_dask_cluster_gives_the_local_results(experiment, serial, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        outcomes = process_all([experiment / "day1"], tmp_path / "dask", config=FAST,
                               scheduler=cluster.scheduler_address)
    assert [o.status for o in outcomes] == ["done", "done"]
    _same_kinematics(serial, tmp_path / "dask")


def test_unreachable_scheduler_is_a_clear_error(experiment, tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr("pipeline.batch.CONNECT_TIMEOUT", "1s")
    with pytest.raises(InputError, match="cannot reach the Dask scheduler"):
        process_all([experiment / "day1"], tmp_path / "x", config=FAST,
                    scheduler="tcp://127.0.0.1:9")


def _fake_process(fail: dict):
    """A stand-in for process_movie: raises ``fail[name]`` for those movies, else succeeds."""
    from pipeline.process import ProcessResult

    def run(movie, out_root, **kw):
        movie = Path(movie)
        if movie.name in fail:
            raise fail[movie.name]
        (Path(out_root) / movie.name).mkdir(parents=True, exist_ok=True)
        return ProcessResult(Path(out_root) / movie.name, 1, 0.0, 1.0, {}, {})

    return run


def test_an_unexpected_error_fails_its_movie_only(experiment, tmp_path, monkeypatch):
    monkeypatch.setattr("pipeline.batch.process_movie",
                        _fake_process({"fly1": ZeroDivisionError("float division by zero")}))
    out = tmp_path / "out"
    got = {o.movie.name: o for o in process_all([experiment / "day1"], out, config=FAST,
                                                overwrite=True)}
    assert got["fly2"].status == "done"  # the movie after the bad one still ran
    assert got["fly1"].status == "failed"
    assert got["fly1"].message.startswith("unexpected error (ZeroDivisionError: float "
                                          "division by zero); traceback in ")
    trace = out / ".logs" / "fly1.traceback.txt"
    assert "Traceback" in trace.read_text() and str(trace) in got["fly1"].message
    assert list(pd.read_csv(out / "batch_summary.csv").status) == ["failed", "done"]
    # once the movie succeeds, its stale traceback goes
    monkeypatch.setattr("pipeline.batch.process_movie", _fake_process({}))
    process_all([experiment / "day1"], out, config=FAST, overwrite=True)
    assert not trace.exists()


def test_ctrl_c_stops_the_batch(experiment, tmp_path, monkeypatch):
    monkeypatch.setattr("pipeline.batch.process_movie",
                        _fake_process({"fly1": KeyboardInterrupt()}))
    with pytest.raises(KeyboardInterrupt):
        process_all([experiment / "day1"], tmp_path / "out", config=FAST, overwrite=True)
    assert not (tmp_path / "out" / "fly2").exists()


def _snapshot(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


@pytest.mark.slow
def test_outputs_are_replaced_as_a_unit(experiment, first_run, tmp_path, monkeypatch):
    from pipeline.process import process_movie

    out = tmp_path / "out"
    shutil.copytree(first_run[1] / "fly1", out / "fly1")
    before = _snapshot(out / "fly1")

    def killed(*args, **kwargs):  # dies after kinematics.csv of the new set was written
        raise KeyboardInterrupt

    monkeypatch.setattr("pipeline.process._analyse", killed)
    with pytest.raises(KeyboardInterrupt):
        process_movie(experiment / "day1" / "fly1", out, config=FAST)
    assert _snapshot(out / "fly1") == before  # the old complete set, untouched
    assert sorted(p.name for p in out.iterdir()) == ["fly1"]  # nothing half-written beside


def test_a_run_killed_mid_swap_keeps_the_old_set(experiment, first_run, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(first_run[1] / "fly1", out / ".fly1.old")  # killed between the renames
    shutil.copytree(first_run[1] / "fly1", out / ".fly1.partial")  # and a stale new set
    (out / ".fly1.partial" / "reconstruction.json").unlink()
    before = _snapshot(out / ".fly1.old")
    # `hullrec report` and the batch both put the old set back before anything else
    from pipeline.cli import cli

    r = CliRunner().invoke(cli, ["report", str(out)])
    assert r.exit_code == 0, r.output
    assert _snapshot(out / "fly1").keys() == before.keys() | {"report.png"}
    assert not (out / ".fly1.old").exists()
    r = CliRunner().invoke(cli, ["report", str(out / ".fly1.partial")])
    assert r.exit_code == 1 and "not a complete set" in r.output
    got = process_all([experiment / "day1" / "fly1"], out, config=FAST)
    assert got[0].status == "skipped"  # the recovered set is complete and current


@pytest.mark.slow
def test_a_missing_report_is_redrawn(experiment, first_run, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(first_run[1] / "fly1", out / "fly1")
    (out / "fly1" / "report.png").unlink()
    (out / "fly1" / "wingbeats.csv").rename(out / "fly1" / "moved.csv")
    # without its full set a folder is not complete: redone, not skipped
    assert process_all([experiment / "day1" / "fly1"], out, config=FAST)[0].status == "done"
    (out / "fly1" / "report.png").unlink()
    got = process_all([experiment / "day1" / "fly1"], out, config=FAST)[0]
    assert got.status == "skipped" and got.message.endswith("report.png redrawn")
    assert (out / "fly1" / "report.png").stat().st_size > 10_000
    assert not (out / "fly1" / "moved.csv").exists()  # the folder was replaced whole


#: (kills, earliest and latest moment in s): by default one kill while a movie is being
#: processed (after the ~2 s start-up); under -m slow eight, from start-up to the end.
KILL_MOMENTS = [pytest.param(1, 2.5, 6.0, id="short"),
                pytest.param(8, 0.5, 10.0, id="long", marks=pytest.mark.slow)]


@pytest.mark.parametrize("kills, earliest, latest", KILL_MOMENTS)
def test_a_batch_killed_at_any_moment_resumes_to_the_same_results(experiment, serial, tmp_path,
                                                                    rng, kills, earliest,
                                                                    latest):
    import signal
    import subprocess
    import sys

    from pipeline.process import outputs_complete

    settings = tmp_path / "fast.toml"
    settings.write_text("".join(f"{k} = {v}\n" for k, v in
                                (("background_frames", FAST.background_frames),
                                 ("hinge_frames", FAST.hinge_frames))))
    out = tmp_path / "out"
    cmd = [sys.executable, "-c", "from pipeline.cli import main; main()", "process",
           str(experiment / "day1"), "-o", str(out), "--config", str(settings)]

    def same_as_uninterrupted(folder: Path, name: str) -> None:
        assert outputs_complete(folder), sorted(p.name for p in folder.iterdir())
        pd.testing.assert_frame_equal(pd.read_csv(folder / "kinematics.csv"),
                                      pd.read_csv(serial / name / "kinematics.csv"))

    # the first kill hits a run replacing complete outputs; later ones alternate between runs
    # that start from what the previous kill left and runs that redo finished movies
    shutil.copytree(serial / "fly1", out / "fly1")
    shutil.copytree(serial / "fly2", out / "fly2")
    killed = 0
    for k, moment in enumerate(rng.uniform(earliest, latest, kills)):
        p = subprocess.Popen(cmd + ([] if k % 2 else ["--overwrite"]), start_new_session=True,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            p.wait(timeout=moment)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
            killed += 1
        for name in ("fly1", "fly2"):  # the old complete set or the new one, never nothing
            if (out / name).exists():
                same_as_uninterrupted(out / name, name)
            else:
                same_as_uninterrupted(out / f".{name}.old", name)
    assert killed >= max(1, kills // 2)  # the kills did land while the batch was running
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    for name in ("fly1", "fly2"):
        same_as_uninterrupted(out / name, name)
    assert set(pd.read_csv(out / "batch_summary.csv").status) <= {"done", "skipped"}


def test_pool_workers_start_with_one_blas_thread(monkeypatch):
    """numpy reads the BLAS's thread count when it loads, which a spawned worker does before
    its initializer runs: the pool's workers get it in the environment they start with, and
    the batch's own environment is as it was afterwards."""
    from pipeline.batch import BLAS_THREAD_VARS, _one_blas_thread

    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "8")
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    with _one_blas_thread():
        assert {os.environ[v] for v in BLAS_THREAD_VARS} == {"1"}
    assert os.environ["OPENBLAS_NUM_THREADS"] == "8" and "MKL_NUM_THREADS" not in os.environ
    with pytest.raises(KeyboardInterrupt), _one_blas_thread():
        raise KeyboardInterrupt
    assert os.environ["OPENBLAS_NUM_THREADS"] == "8"
