"""The live tests' own helpers: a server whose port another socket holds is started again
(tests.live_helpers.listening), and a failure says so at once instead of after a timeout."""
import socket
import threading
import time

import pytest

from tests.live_helpers import LOOP, listening, need


def _str2str(port: int) -> list:
    return [need("str2str"), "-in", f"tcpcli://{LOOP}:1", "-out", f"tcpsvr://:{port}", "-s", "0"]


@pytest.mark.parametrize("holder", ["bound", "listening"])
def test_a_server_whose_port_is_taken_is_retried_then_named(holder):
    s = socket.socket()
    s.bind((LOOP, 0))
    port = s.getsockname()[1]
    if holder == "listening":
        s.listen()
    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match="str2str exited"):
        listening(_str2str(port), port, tries=2)
    assert time.monotonic() - t0 < 5.0          # not wait_port's 10 s timeout
    threading.Timer(0.3, s.close).start()       # the port comes free between the tries
    p = listening(_str2str(port), port, tries=3)
    try:
        assert p.p.poll() is None
        with socket.create_connection((LOOP, port), timeout=1.0):
            pass
    finally:
        p.stop()
