"""Issue 33 class 6 and issue 32 item 9: Ray failures exit 2 with one line within seconds.

No cluster is started: a port that accepts TCP but is not Ray (a plain socket server), a
silent one, and a ``ray.init`` that fails as a client without the cluster's token does.
"""

from __future__ import annotations

import socket
import threading
import time

import pytest

from arm3dof import distributed


@pytest.fixture
def server():
    """A TCP server on 127.0.0.1 that answers each connection with ``reply`` (None: says nothing)."""
    servers = []

    def start(reply: bytes | None) -> str:
        sock = socket.socket()
        sock.bind(("127.0.0.1", 0))
        sock.listen(8)
        servers.append(sock)

        def serve():
            while True:
                try:
                    conn, _ = sock.accept()
                except OSError:
                    return
                if reply is not None:
                    conn.recv(64)
                    conn.sendall(reply)
                    conn.close()
                else:
                    servers.append(conn)  # held open, silent

        threading.Thread(target=serve, daemon=True).start()
        return f"127.0.0.1:{sock.getsockname()[1]}"

    yield start
    for s in servers:
        s.close()


@pytest.mark.parametrize(
    "reply, match",
    [(b"HTTP/1.1 400 Bad Request\r\n\r\n", "is not a Ray head"), (None, "does not answer as a Ray head")],
)
def test_a_port_that_is_not_ray_is_refused_within_the_timeout(server, reply, match):
    address = server(reply)
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=match):
        distributed.check_ray_address(address, timeout=1.0)
    assert time.perf_counter() - t0 < 5


def test_a_grpc_server_passes_the_probe(server):
    settings = b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"  # what an HTTP/2 server sends first
    assert distributed.check_ray_address(server(settings), timeout=1.0)[0] == "127.0.0.1"


def test_robustness_against_a_wrong_service_is_one_line(server, capsys):
    from arm3dof.commands import robustness

    address = server(b"SSH-2.0-OpenSSH_9.6\r\n")
    t0 = time.perf_counter()
    assert robustness.main(["--plants", "4", "--backend", "ray", "--ray-address", address]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is not a Ray head" in err, err
    assert time.perf_counter() - t0 < 30


def test_an_authentication_failure_is_one_line(server, monkeypatch, capsys):
    ray = pytest.importorskip("ray")
    from arm3dof.commands import robustness

    settings = b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"
    address = server(settings)

    def init(**kw):
        raise ray.exceptions.AuthenticationError("Authentication required: the token is missing\n" + "x\n" * 40)

    monkeypatch.setattr(ray, "init", init)
    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "shutdown", lambda: None)
    assert robustness.main(["--plants", "4", "--backend", "ray", "--ray-address", address]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "refused this client's authentication" in err and "RAY_AUTH_TOKEN" in err


@pytest.mark.parametrize("rc, word", [(143, "terminated"), (130, "interrupted")])
def test_a_signal_raised_inside_c_code_is_still_one_line(capsys, rc, word):
    """Issue 33 class 8: SIGTERM during ray.get came back as a SystemError wrapping it (exit 1, a traceback)."""
    from arm3dof.commands._cli import Terminated, run_command

    def body():
        try:
            raise Terminated if rc == 143 else KeyboardInterrupt
        except BaseException as exc:
            raise SystemError("<built-in method __new__> returned a result with an exception set") from exc

    assert run_command("arm3dof robustness", body) == rc
    assert capsys.readouterr().err == f"arm3dof robustness: {word}; no result written\n"
