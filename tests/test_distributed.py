"""`granfric sweep` over two processes (jax.distributed, 127.0.0.1) gives the one-process table."""

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from fitting.cli import main

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ["sweep", "--k", "134.7,1077", "--M", "0.0109", "--V-min", "1e-6", "--V-max", "2e-2"]
SWEEP += ["--n-V", "21", "--chunk-size", "8", "--no-progress"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run(argv, n_devices):
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={n_devices}")
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.Popen(
        [sys.executable, "-m", "fitting.cli", *argv],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait(proc):
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    return out


def test_two_processes_give_the_one_process_table(tmp_path):
    one, two = tmp_path / "one.csv", tmp_path / "two.csv"
    coordinator = f"127.0.0.1:{_free_port()}"
    flags = ["--coordinator", coordinator, "--num-processes", "2"]
    procs = [_run([*SWEEP, "--out", str(two), *flags, "--process-id", str(i)], 1) for i in (0, 1)]
    single = _run([*SWEEP, "--out", str(one)], 1)
    outs = [_wait(p) for p in procs]
    _wait(single)
    assert "42 points" in outs[0] and "granfric sweep" not in outs[1]  # process 0 writes
    text = two.read_text()
    assert text == one.read_text()
    regimes = {line.split(",")[3] for line in text.splitlines()[1:]}
    assert regimes == {"stick-slip", "oscillatory", "steady-sliding"}


@pytest.mark.parametrize(
    "flags, fragment",
    [
        (["--coordinator", "127.0.0.1:1234"], "go together"),
        (["--coordinator", "nohost", "--num-processes", "2", "--process-id", "0"], "HOST:PORT"),
        (["--coordinator", "h:1", "--num-processes", "0", "--process-id", "0"], ">= 1"),
        (["--coordinator", "h:1", "--num-processes", "2", "--process-id", "2"], "0..1"),
        # In this process JAX has started already (granfric is imported).
        (
            ["--coordinator", "127.0.0.1:1", "--num-processes", "2", "--process-id", "1"],
            "cannot start jax.distributed",
        ),
    ],
)
def test_bad_distributed_flags_exit_2_with_one_line(tmp_path, capsys, flags, fragment):
    assert main([*SWEEP, "--out", str(tmp_path / "x.csv"), *flags]) == 2
    err = capsys.readouterr().err
    assert fragment in err and len(err.strip().splitlines()) == 1
