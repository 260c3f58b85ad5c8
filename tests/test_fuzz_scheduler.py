"""Fuzz: the scheduler's door. Local listeners on 127.0.0.1 that never answer, answer junk,
or hang up; addresses that cannot be one. Each ends in a one-line error naming the address,
within the child's deadline (a hang fails the test) and with no traceback at exit."""

from __future__ import annotations

import socket
import threading

import numpy as np
import pytest
from fuzzing import CLI_LOOP, assert_clean, run_child

pytest.importorskip("distributed")


class Listener:
    """A TCP server on 127.0.0.1 that accepts every connection and then ``mode``s:
    "silent" (holds it open, says nothing), "junk" (an HTTP error, then closes) or
    "hangup" (closes at once)."""

    def __init__(self, mode: str):
        self.mode = mode
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.held: list[socket.socket] = []
        self.accepted = 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while not self.stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            self.accepted += 1
            if self.mode == "silent":
                self.held.append(conn)
            elif self.mode == "junk":
                conn.sendall(b"HTTP/1.0 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
                conn.close()
            else:
                conn.close()

    def close(self):
        self.stop.set()
        self.thread.join(5)
        for c in self.held:
            c.close()
        self.sock.close()


@pytest.fixture
def movie(tmp_path):
    data = tmp_path / "m.npy"
    np.save(data, np.kron(np.arange(1, 17).reshape(4, 4), np.ones((16, 16), int)))
    return data


@pytest.mark.parametrize("mode", ["silent", "junk", "hangup"])
def test_a_scheduler_that_does_not_answer_is_a_clear_error_within_the_timeout(
        tmp_path, movie, mode):
    """infer --scheduler at a local listener that is not a dask scheduler: exit 2 after about
    --scheduler-timeout seconds, one line naming the address; the listener was reached."""
    srv = Listener(mode)
    try:
        address = f"tcp://127.0.0.1:{srv.port}"
        res = run_child(argv=["infer", movie, "-o", tmp_path / "out", "--scheduler", address,
                              "--scheduler-timeout", "2", "--quiet"], timeout=90)
    finally:
        srv.close()
    assert_clean(res)
    assert res["rc"] == 2, res["err"][-2000:]
    errors = [ln for ln in res["err"].splitlines() if ln.startswith("tissuestress infer: error")]
    assert len(errors) == 1 and f"--scheduler {address}: no dask scheduler" in errors[0], \
        res["err"]
    assert srv.accepted >= 1  # it really waited on this listener, not on a refused port


def test_a_sweep_to_a_silent_scheduler_is_a_clear_error(tmp_path):
    srv = Listener("silent")
    try:
        address = f"tcp://127.0.0.1:{srv.port}"
        res = run_child(argv=["sweep", "--p0", "3.7", "--seeds", "0", "--n-cells", "16",
                              "--gamma-max", "0.004", "-o", tmp_path / "sw", "--scheduler",
                              address, "--scheduler-timeout", "2", "--no-progress"],
                        timeout=90)
    finally:
        srv.close()
    assert_clean(res)
    assert res["rc"] == 2 and f"--scheduler {address}: no dask scheduler answered within 2 s" \
        in res["err"], res["err"][-2000:]


def test_addresses_that_cannot_be_one_are_refused_at_once(tmp_path, movie):
    """Bad addresses: a clear error before anything runs, and no Client left to print a
    traceback from its __del__ at exit (it used to, 40 s later): the child's whole output
    is checked after it exited."""
    addresses = ["garbage", "", "tcp://", "http://127.0.0.1:80", "tcp://127.0.0.1:notaport",
                 "tcp://[::1"]
    cases = {a: ["infer", str(movie), "-o", str(tmp_path / f"out{i}"), "--scheduler", a,
                 "--quiet"] for i, a in enumerate(addresses)}
    res = run_child(CLI_LOOP.format(cases=cases), timeout=90)
    assert_clean(res)
    got = res["data"]
    assert got is not None, res["err"][-3000:]
    for a in addresses:
        rc, err = got[a]
        assert rc == 2 and "not a scheduler address" in err and err.count("\n") == 1, (a, err)
    assert not any(p.name.startswith("out") for p in tmp_path.iterdir())
