"""The fri-emulator, fri-client and fri-bench commands, over real UDP sockets on 127.0.0.1."""

import json
import socket
import subprocess
import sys

import pytest

pytest.importorskip("google.protobuf")

from hri_env.cli import main


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.mark.extras
def test_emulator_and_client_commands_run_a_session(capsys):
    port = free_port()
    client = subprocess.Popen(
        [sys.executable, "-m", "hri_env.cli", "fri-client", "--move-joint", "2",
         "--listen", f"127.0.0.1:{port}", "--duration", "30", "--version", "2.5"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    try:
        ready = client.stdout.readline()  # the client listens before the emulator sends
        assert "FRI 2.5 client on" in ready, client.stderr.read()
        status = main(
            ["fri-emulator", "--client", f"127.0.0.1:{port}", "--send-period-ms", "5",
             "--version", "2.5", "--duration", "3"]
        )  # fmt: skip
        out, err = client.communicate(timeout=30)
    finally:
        if client.poll() is None:
            client.kill()
    assert status == 0
    emulator_out = capsys.readouterr().out
    assert "COMMANDING_ACTIVE" in emulator_out
    assert "safety stops 0" in emulator_out
    assert "COMMANDING_ACTIVE" in out, err
    assert "IDLE" in out  # the emulator ended the session


@pytest.mark.extras
def test_bench_command_writes_results_and_a_plot(tmp_path, capsys):
    status = main(
        ["fri-bench", "--duration", "1.5", "--send-period-ms", "5", "--fuzz", "20000",
         "--out", str(tmp_path), "--json"]
    )  # fmt: skip
    assert status == 0
    printed = json.loads(capsys.readouterr().out)
    written = json.loads((tmp_path / "results.json").read_text())
    assert printed == written
    assert written["fuzz"]["datagrams"] == 20000 and written["fuzz"]["escaped"] == []
    (run,) = written["runs"]
    assert run["send_period_ms"] == 5 and run["cycles"] >= 290
    assert run["replies"] > 0 and run["reply_p50_us"] > 0
    assert run["reply_p50_us"] <= run["reply_p99_us"] <= run["reply_max_us"]
    assert 0.0 < run["active_fraction"] < 1.0
    assert abs(sum(run["quality_fractions"].values()) - 1.0) < 1e-9
    assert (tmp_path / "fri_bench_5ms.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["fri-emulator", "--faults", "jitter=0.1", "--duration", "1"], "unknown fault"),
        (["fri-emulator", "--duration", "-1"], "--duration"),
        (["fri-client", "--move-joint", "9", "--duration", "1"], "joint must be in 1..7"),
        (["fri-bench", "--duration", "0"], "--duration"),
    ],
)
def test_bad_arguments_exit_2_with_a_message(argv, message, capsys):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_a_bad_address_is_refused_by_argparse(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["fri-emulator", "--client", "localhost"])
    assert exit_info.value.code == 2
    assert "expected HOST:PORT" in capsys.readouterr().err
