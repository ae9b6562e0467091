"""``ftc sweep`` end to end: runs.csv as the contract says, resume, refusals, progress."""
from __future__ import annotations

import csv
import io
import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Iterator

import pytest

from ftc_control.cli.main import main
from ftc_control.cli.progress import Progress
from ftc_control.cli.sweep import progress_text
from ftc_control.core.simulation.scenario import scenario_path

PARAMS = str(scenario_path("oftc1"))
GRID = ["--grid", "ftc_controller:alpha=0.7,0.8,0.9", "--grid", "rate_hz=500.0,1000.0"]


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    """One local Dask cluster for the module's studies (a sweep's own LocalCluster costs a few
    seconds to start; test_a_sweep_with_no_options_runs_on_its_own_local_cluster does it)."""
    from distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=logging.CRITICAL) as c:
        yield c.scheduler_address


def sweep(out: Path, *extra: str, runs: int = 3, duration: str = "0.3") -> list[str]:
    return ["sweep", "--params", PARAMS, *GRID, "--runs", str(runs), "--duration", duration,
            "--transient", "0.1", "--output", str(out), *extra]


def rows(out: Path) -> list[dict[str, str]]:
    with (out / "runs.csv").open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_runs_csv_has_every_run_once_in_the_contracts_columns(
        tmp_path: Path, scheduler: str, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "s"
    assert main(sweep(out, "--scheduler", scheduler)) == 0
    got = rows(out)
    header = next(csv.reader(io.StringIO((out / "runs.csv").read_text())))
    assert header[:6] == ["run", "ftc_controller:alpha", "rate_hz", "seed", "status", "reason"]
    assert header[6:12] == [f"joint1.{m}" for m in (
        "rms_tracking_error_rad", "max_tracking_error_rad", "settling_time_s",
        "rms_velocity_error_rad_s", "peak_torque_nm", "torque_total_variation_nm")]
    assert [int(r["run"]) for r in got] == list(range(18))
    assert [r["seed"] for r in got[:4]] == ["0", "1", "2", "0"]
    assert {(r["ftc_controller:alpha"], r["rate_hz"]) for r in got[3:6]} == {("0.7", "1000.0")}
    assert all(r["status"] == "ok" for r in got)
    for name in ("study.json", "sweep.json", "summary.md", "sweep_tracking_error.png",
                 "sweep_torque_variation.png"):
        assert (out / name).is_file()
    doc = json.loads((out / "sweep.json").read_text())
    assert len(doc["points"]) == 6 and doc["best"] is not None
    assert "Best point" in (out / "summary.md").read_text()
    assert "18 runs" in capsys.readouterr().err


def test_the_result_does_not_depend_on_workers_or_batching(tmp_path: Path,
                                                          scheduler: str) -> None:
    """One task per run on two workers, and everything in large batches: the same bytes."""
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(sweep(a, "--scheduler", scheduler, "--task-seconds", "1e-6", "--quiet")) == 0
    assert main(sweep(b, "--scheduler", scheduler, "--task-seconds", "100", "--quiet")) == 0
    assert (a / "runs.csv").read_bytes() == (b / "runs.csv").read_bytes()


def test_a_failing_point_is_rows_with_their_reason(tmp_path: Path, scheduler: str) -> None:
    out = tmp_path / "f"
    argv = ["sweep", "--params", PARAMS, "--grid",
            "plant_simulator:model.inertia=[1.0,1.0,2.0,2.0],[2.351,0.084,0.102,0.038]",
            "--duration", "0.3", "--transient", "0.1", "--output", str(out),
            "--scheduler", scheduler, "--quiet"]
    assert main(argv) == 0
    got = rows(out)
    assert [r["status"] for r in got] == ["failed", "ok"]
    assert "positive definite" in got[0]["reason"] and got[0]["seed"] == ""
    assert "failed" in (out / "summary.md").read_text()


def test_interrupted_then_resumed_computes_only_the_missing_runs(tmp_path: Path,
                                                                 scheduler: str) -> None:
    """SIGINT to the client half-way (a subprocess on the same cluster), then --resume: the
    rows kept are not computed again, and the result equals an uninterrupted study's."""
    out = tmp_path / "r"
    argv = sweep(out, "--scheduler", scheduler, "--task-seconds", "1e-6", runs=40)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "ftc_control.cli.main", *argv], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    n = 0
    while time.monotonic() < deadline:
        if (out / "runs.csv").exists():
            n = len((out / "runs.csv").read_text().splitlines()) - 1
            if n >= 30:
                break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    kept = len((out / "runs.csv").read_text().splitlines()) - 1
    assert 30 <= kept < 240, err
    # a torn last line, as if the client died while writing it, is dropped
    with (out / "runs.csv").open("a") as fh:
        fh.write("999,0.7,500.0,3,o")
    assert main(sweep(out, "--scheduler", scheduler, runs=40, duration="0.3")) == 2  # no --resume
    assert main(sweep(out, "--scheduler", scheduler, "--resume", "--quiet", runs=40)) == 0
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["engine"]["runs"] == 240 - kept
    ref = tmp_path / "ref"
    assert main(sweep(ref, "--scheduler", scheduler, "--quiet", runs=40)) == 0
    assert (out / "runs.csv").read_bytes() == (ref / "runs.csv").read_bytes()
    # resuming a complete study computes nothing
    assert main(sweep(out, "--scheduler", "tcp://127.0.0.1:9", "--resume", "--quiet",
                      runs=40)) == 0


@pytest.mark.parametrize("change, what", [
    (["--runs", "4"], "runs"), (["--seed", "1"], "seed"), (["--duration", "0.4"], "duration_s"),
])
def test_resume_refuses_another_studys_output(tmp_path: Path, scheduler: str,
                                              capsys: pytest.CaptureFixture,
                                              change: list, what: str) -> None:
    out = tmp_path / "o"
    assert main(sweep(out, "--scheduler", scheduler, "--quiet")) == 0
    capsys.readouterr()
    argv = sweep(out, "--scheduler", scheduler, "--resume")
    argv += change
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "holds another study" in err and what in err and "'--resume'" in err


def test_output_of_another_command_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture
                                              ) -> None:
    out = tmp_path / "mc"
    out.mkdir()
    (out / "runs.csv").write_text("version,run\n")
    assert main(sweep(out, "--resume")) == 2
    assert "not the output of ftc sweep" in capsys.readouterr().err


@pytest.mark.parametrize("grid, match", [
    ("ftc_controller:alhpa=0.7,0.8", "unknown grid parameter"),
    ("ftc_controller:alpha=0.7,1.2", "refused by ftc_controller's table"),
])
def test_bad_grids_are_refused_before_any_run(tmp_path: Path, capsys: pytest.CaptureFixture,
                                              grid: str, match: str) -> None:
    t0 = time.monotonic()
    assert main(["sweep", "--params", PARAMS, "--grid", grid, "--output",
                 str(tmp_path / "x"), "--scheduler", "tcp://127.0.0.1:9"]) == 2
    assert match in capsys.readouterr().err
    assert time.monotonic() - t0 < 5 and not (tmp_path / "x").exists()


def test_an_unreachable_scheduler_is_a_clear_error_within_10_s(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    t0 = time.monotonic()
    assert main(sweep(tmp_path / "u", "--scheduler", "tcp://127.0.0.1:9")) == 2
    assert time.monotonic() - t0 < 10.0
    err = capsys.readouterr().err
    assert "no Dask scheduler answered" in err and "127.0.0.1:9" in err


def test_a_grid_from_a_yaml_file(tmp_path: Path, scheduler: str) -> None:
    g = tmp_path / "grid.yaml"
    g.write_text("ftc_controller:k1: [[50.0, 50.0], [80.0, 80.0]]\n"
                 "ftc_controller:switching: [sgn, sat]\n")
    out = tmp_path / "g"
    assert main(["sweep", "--params", PARAMS, "--grid", str(g), "--duration", "0.3",
                 "--transient", "0.1", "--output", str(out), "--scheduler", scheduler,
                 "--quiet", "--constraint", "torque_total_variation_nm<=1.0e+9"]) == 0
    got = rows(out)
    assert [(r["ftc_controller:k1"], r["ftc_controller:switching"]) for r in got] == [
        ("[50.0, 50.0]", "sgn"), ("[50.0, 50.0]", "sat"), ("[80.0, 80.0]", "sgn"),
        ("[80.0, 80.0]", "sat")]
    assert "torque_total_variation_nm <= 1e+09" in (out / "summary.md").read_text()


@pytest.mark.slow
def test_a_sweep_with_no_options_runs_on_its_own_local_cluster(tmp_path: Path) -> None:
    out = tmp_path / "l"
    assert main(["sweep", "--params", PARAMS, "--grid", "ftc_controller:alpha=0.7,0.8",
                 "--duration", "0.2", "--transient", "0.1", "--output", str(out), "--workers",
                 "2", "--quiet"]) == 0
    assert [r["status"] for r in rows(out)] == ["ok", "ok"]


def test_progress_is_one_line_updated_in_place_on_a_terminal() -> None:
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    tty = Tty()
    p = Progress("ftc sweep", stream=tty)
    p(0.5, progress_text(1000, 3, 2000, 1000, 20.0))
    time.sleep(0.25)
    p(1.0, progress_text(2000, 3, 2000, 2000, 40.0))
    text = tty.getvalue()
    assert text.count("\n") == 1 and text.count("\r") == 2
    assert "1000/2000 runs, 3 failed, 50.0 runs/s, 20 s left" in text
    pipe = io.StringIO()
    p = Progress("ftc sweep", stream=pipe)
    for k in range(11):
        p(k / 10, progress_text(k, 0, 10, k, 1.0 + k))
    assert "\r" not in pipe.getvalue() and pipe.getvalue().count("\n") == 3


def test_montecarlo_takes_a_scheduler(tmp_path: Path, scheduler: str) -> None:
    out = tmp_path / "mc"
    assert main(["montecarlo", "--params", str(scenario_path("oftc1_implicit")), "--runs", "3",
                 "--duration", "1.2", "--transient", "0.5", "--baseline", "none",
                 "--output", str(out), "--scheduler", scheduler, "--quiet"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["versions"]["oftc1_implicit"]["runs"] == 3
