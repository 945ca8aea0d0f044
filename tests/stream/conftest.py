"""Stream test fixtures: a real mosquitto broker on 127.0.0.1, and one short simulated run.

The broker is Debian's mosquitto (`make test` installs it with apt when it can); without it the
broker tests skip and say why. It listens on 127.0.0.1 only, on a free port, with a config file
holding `listener PORT 127.0.0.1`, `allow_anonymous true`, `persistence false`.
"""
from __future__ import annotations

import shutil
import socket
import subprocess
import time
from pathlib import Path

import pytest

from helpers import free_port

MOSQUITTO = shutil.which("mosquitto") or next((p for p in ("/usr/sbin/mosquitto", "/usr/bin/mosquitto") if Path(p).exists()), None)
SIM = ("intersection", 6, 0)     # scenario, frames, seed of the shared simulated run


class Broker:
    """One mosquitto process on 127.0.0.1:port; kill() and start() again on the same port."""

    def __init__(self, folder: Path):
        self.host, self.port = "127.0.0.1", free_port()
        self.conf = folder / "mosquitto.conf"
        self.conf.write_text(f"listener {self.port} 127.0.0.1\nallow_anonymous true\npersistence false\n")
        self.log = folder / "mosquitto.log"
        self.proc: subprocess.Popen | None = None

    def start(self, timeout: float = 10.0) -> None:
        with open(self.log, "ab") as fh:
            self.proc = subprocess.Popen([MOSQUITTO, "-c", str(self.conf)], stdout=fh, stderr=subprocess.STDOUT)
        end = time.monotonic() + timeout
        while time.monotonic() < end:                   # bounded: until it accepts a connection
            if self.proc.poll() is not None:
                raise RuntimeError(f"mosquitto exited: {self.log.read_text()[-500:]}")
            try:
                with socket.create_connection((self.host, self.port), timeout=0.2):
                    return
            except OSError:
                time.sleep(0.05)
        raise RuntimeError(f"mosquitto did not listen on {self.port} within {timeout} s")

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)
        self.proc = None

    @property
    def address(self) -> str:
        return f"{self.host}:{self.port}"


@pytest.fixture
def broker(tmp_path):
    if MOSQUITTO is None:
        pytest.skip("mosquitto not installed (make test installs it with apt; by hand: apt-get install -y mosquitto)")
    b = Broker(tmp_path)
    b.start()
    yield b
    b.kill()


@pytest.fixture(scope="session")
def sim_run(tmp_path_factory):
    """(sequence folder, [(scan, CurbResult)]) of a short simulated intersection, geometric detector on its labels."""
    from curbnet import sim
    from curbnet.detector import CurbDetector
    from curbnet.io import load_sequence
    scenario, frames, seed = SIM
    folder = sim.write_sequence(tmp_path_factory.mktemp("stream_sim") / "seq", scenario, frames, seed)
    det = CurbDetector()
    return folder, [(scan, det.process(scan)) for scan in load_sequence(folder)]
