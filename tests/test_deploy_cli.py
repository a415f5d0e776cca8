"""hri-env deploy against hri-env fri-emulator in another process, replay sources, and report."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("google.protobuf")

from hri_env.cli import main
from hri_env.hardware.keypoint_stream import encode_json


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def ran_through(status: int, out: str) -> bool:
    """Whether a deploy ran to its end or to the client's own stop for connection quality.

    A busy machine may let replies miss the 5 ms period often enough for the emulator to
    rate the connection below GOOD; the client then stops the robot, as it must (CI saw it
    once in 1190 tests). That stop is the client's, not the plumbing's under test here, and
    the log and the report must be complete either way.
    """
    return status == 0 or (status == 1 and "stop: connection quality" in out)


def _emulator(port: int, duration_s: float) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "hri_env.cli", "fri-emulator", "--client", f"127.0.0.1:{port}",
         "--send-period-ms", "5", "--duration", str(duration_s)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip


@pytest.mark.extras
def test_deploy_against_the_emulator_command_then_report(tmp_path, capsys):
    port = free_port()
    emulator = _emulator(port, 9.0)
    try:
        status = main(
            ["deploy", "--listen", f"127.0.0.1:{port}", "--keypoints", "sim", "--policy",
             "scenario5", "--cycles", "1", "--duration", "7", "--sensor", "perfect",
             "--log", str(tmp_path),
             # the plumbing is under test here, not the watchdogs (test_deploy_runner):
             # generous limits, so that a loaded machine does not stop the run
             "--missing-frames", "30", "--max-frame-age-ms", "1000",
             "--policy-deadline-ms", "500"]
        )  # fmt: skip
    finally:
        emulator.kill()
        emulator.wait(5)
    out = capsys.readouterr().out
    assert ran_through(status, out), out
    assert "decisions" in out and "judged: task_time_s" in out
    assert main(["report", str(tmp_path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    row = summary["row"]
    assert row["policy"] == "scenario5" and row["seed"] == 0
    for key in ("task_time_s", "cycles", "violation_time_s", "unsafe_contacts", "completed"):
        assert key in row
    assert summary["decisions"] > 30 and summary["latency_p50_us"] > 0
    assert (tmp_path / "timeline.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "summary.json").read_text())["row"] == row


@pytest.mark.extras
def test_deploy_from_a_replayed_recording_is_not_judged(tmp_path, capsys, paper_cell):
    from hri_env.hardware.sim_source import SimulatedOperator

    source = SimulatedOperator(paper_cell, "replace_object", seed=0, sensor="perfect")
    lines = []
    for k in range(30):
        t = k / 30
        camera_points = source.camera.to_camera(source.keypoints_at(t))
        lines.append(encode_json(k, 1000.0 + t, camera_points, np.full(18, 0.9)).decode())
    recording = tmp_path / "rec.jsonl"
    recording.write_text("\n".join(lines) + "\n")
    port = free_port()
    emulator = _emulator(port, 8.0)
    try:
        status = main(
            ["deploy", "--listen", f"127.0.0.1:{port}", "--keypoints", f"replay:{recording}",
             "--cycles", "1", "--duration", "5", "--log", str(tmp_path / "log")]
        )  # fmt: skip
    finally:
        emulator.kill()
        emulator.wait(5)
    captured = capsys.readouterr()
    assert ran_through(status, captured.out), captured.out + captured.err
    assert main(["report", str(tmp_path / "log")]) == 0
    out = capsys.readouterr().out
    assert "not judged" in out and "decision latency" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["deploy", "--keypoints", "tcp://x"], "--keypoints must be"),
        (["deploy", "--duration", "0"], "--duration"),
        (["deploy", "--keypoints", "replay:/nonexistent.jsonl", "--dry-run"], "error"),
    ],
)
def test_deploy_bad_arguments(argv, message, capsys, tmp_path):
    assert main([*argv, "--log", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err


def test_report_of_a_folder_that_is_no_log(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "not a deploy log" in capsys.readouterr().err


def test_torn_last_line_of_a_crashed_log_is_skipped(tmp_path):
    from hri_env.hardware.log import CycleLog, read_log, write_document

    log = CycleLog(tmp_path)
    log.write({"k": "e", "t": time.time(), "what": "session MONITORING_WAIT"})
    log.close()
    write_document(tmp_path, "run.json", {"policy": "x", "keypoints": "udp://127.0.0.1:1"})
    with (tmp_path / "cycles.jsonl").open("a") as f:
        f.write('{"k":"c","t":1.0,"q":[0.1')  # the crash
    run, records = read_log(tmp_path)
    assert run["policy"] == "x" and len(records) == 1


def test_cycle_log_keeps_every_record_of_two_threads_in_order(tmp_path):
    import threading

    from hri_env.hardware.log import CycleLog, read_log, write_document

    log = CycleLog(tmp_path)

    def burst(kind: str) -> None:
        for i in range(2000):
            log.write({"k": kind, "t": float(i), "x": math.nan if i == 7 else 1.5})

    threads = [threading.Thread(target=burst, args=(kind,)) for kind in ("c", "d")]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    log.close()
    write_document(tmp_path, "run.json", {"policy": "x"})
    _, records = read_log(tmp_path)
    for kind in ("c", "d"):
        mine = [r for r in records if r["k"] == kind]
        assert [r["t"] for r in mine] == [float(i) for i in range(2000)]
        assert mine[7]["x"] is None and mine[8]["x"] == 1.5  # NaN written as null


@pytest.mark.expensive
def test_sigterm_stops_the_dry_run_then_exits(tmp_path):
    import signal

    from hri_env.hardware.log import read_log

    process = subprocess.Popen(
        [sys.executable, "-m", "hri_env.cli", "deploy", "--dry-run", "--cycles", "1",
         "--duration", "60", "--log", str(tmp_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    try:
        end = time.monotonic() + 60.0
        while time.monotonic() < end:  # until commanding is active and the robot moves
            if (tmp_path / "cycles.jsonl").exists():
                _, records = read_log(tmp_path)
                if any(r["k"] == "c" and r.get("sd", 0.0) > 0.0 for r in records):
                    break
            time.sleep(0.2)
        sent = time.time()
        process.send_signal(signal.SIGTERM)
        out, err = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, out + err
    _, records = read_log(tmp_path)
    stop = next(r for r in records if r["k"] == "e" and r["what"].startswith("stop"))
    assert "stop requested" in stop["what"] and stop["t"] - sent < 0.1
    cycles = [r for r in records if r["k"] == "c" and "sd" in r]
    assert cycles[-1]["sd"] == 0.0 and cycles[-1]["t"] - sent < 3.5
