"""Issue 28: the shaper server under hostile or heavy clients, over real sockets: read
timeouts, too-deep or malformed JSON, an unwritable save path, simultaneous
connections, and never a traceback on the terminal."""

from __future__ import annotations

import json
import os
import socket
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from hydroqft.shaper import serve
from hydroqft.shaper import server as S


@pytest.fixture(scope="module")
def shaper():
    h = serve("force_nonlinear", save_path=None)
    yield h
    h.stop()


def _raw(h, request: bytes, *, read_timeout: float = 30.0) -> tuple[int, dict, float]:
    """Send `request` as it is over a socket; (status, JSON body, seconds to answer)."""
    t0 = time.perf_counter()
    with socket.create_connection(("127.0.0.1", h.port), timeout=read_timeout) as sock:
        sock.sendall(request)
        data = b""
        while True:
            try:
                chunk = sock.recv(65536)
            except TimeoutError:
                break
            if not chunk:
                break
            data += chunk
            head, sep, body = data.partition(b"\r\n\r\n")
            if sep:
                length = next((int(ln.split(b":")[1]) for ln in head.split(b"\r\n")
                               if ln.lower().startswith(b"content-length:")), None)
                if length is not None and len(body) >= length:
                    break
    elapsed = time.perf_counter() - t0
    head, _, body = data.partition(b"\r\n\r\n")
    status = int(head.split(b" ")[1]) if head else 0
    return status, (json.loads(body) if body else {}), elapsed


def _post(h, route: str, body: bytes, length: int | None = None) -> bytes:
    n = len(body) if length is None else length
    return (f"POST /api/{route} HTTP/1.1\r\nHost: 127.0.0.1:{h.port}\r\n"
            f"X-Hydroqft-Token: {h.token}\r\nContent-Type: application/json\r\n"
            f"Content-Length: {n}\r\n\r\n").encode() + body


def _one_line(obj: dict) -> str:
    assert set(obj) == {"error"}, obj
    assert "\n" not in obj["error"] and "Traceback" not in obj["error"]
    return obj["error"]


def test_json_depth_counts_nesting_outside_strings():
    assert S.json_depth(b'1') == 0
    assert S.json_depth(b'{"a": [1, {"b": []}]}') == 4
    assert S.json_depth(b'{"a": "[[[[{{{"}') == 1
    assert S.json_depth(b'{"a": "\\"[[["}') == 1
    nested = b"[" * 100 + b"]" * 100
    assert S.json_depth(nested) == 100 == json.dumps(json.loads(nested)).count("[")


def test_short_body_gets_408_after_the_read_timeout(shaper, monkeypatch):
    monkeypatch.setattr(S._Handler, "timeout", 0.5)
    status, obj, elapsed = _raw(shaper, _post(shaper, "evaluate", b'{"G": ', length=100))
    assert status == 408
    assert "Content-Length" in _one_line(obj)
    assert 0.4 < elapsed < 5.0


def test_body_cut_short_by_the_client_is_400(shaper):
    with socket.create_connection(("127.0.0.1", shaper.port), timeout=10) as sock:
        sock.sendall(_post(shaper, "evaluate", b'{"G": ', length=100))
        sock.shutdown(socket.SHUT_WR)
        data = b""
        while chunk := sock.recv(65536):
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    assert b" 400 " in head.split(b"\r\n")[0]
    assert "fewer than its Content-Length of 100" in _one_line(json.loads(body))


@pytest.mark.parametrize("depth, status", [(S.MAX_JSON_DEPTH + 1, 400), (100_000, 400)])
def test_too_deep_json_is_400(shaper, depth, status):
    body = b'{"G": ' + b"[" * depth + b"]" * depth + b"}"
    st, obj, _ = _raw(shaper, _post(shaper, "evaluate", body))
    assert st == status
    assert f"more than {S.MAX_JSON_DEPTH} levels" in _one_line(obj)


@pytest.mark.parametrize("body, needle", [(b'{"G": [1, 2', "bad JSON"),
                                          (b"\xff\xfe{}", "bad JSON"),
                                          (b"[1, 2]", "must be an object")])
def test_malformed_json_is_400(shaper, body, needle):
    st, obj, _ = _raw(shaper, _post(shaper, "evaluate", body))
    assert st == 400 and needle in _one_line(obj)


@pytest.mark.parametrize("kind", ["file-as-folder", "read-only folder"])
def test_unwritable_save_path_is_a_clean_4xx(shaper, tmp_path, kind):
    parent = tmp_path / "parent"
    if kind == "file-as-folder":          # unwritable for root too
        parent.write_text("a file, not a folder")
    else:
        if os.geteuid() == 0:
            pytest.skip("root writes into read-only folders")
        parent.mkdir()
        parent.chmod(0o500)
    target = parent / "mine.toml"
    try:
        g = shaper.session.open_payload()["thesis"]["G"]
        body = json.dumps({"G": g, "path": str(target)}).encode()
        st, obj, _ = _raw(shaper, _post(shaper, "save", body))
    finally:
        if parent.is_dir():
            parent.chmod(0o700)
    line = _one_line(obj)
    assert 400 <= st < 500, line
    assert str(target) in line, line
    assert ".tmp" not in line and "staging" not in line, line
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["parent"]


def test_24_simultaneous_connections_are_all_answered(shaper):
    """More connections than workers: they queue; none is reset."""
    barrier = threading.Barrier(24)

    def one(_):
        with socket.create_connection(("127.0.0.1", shaper.port), timeout=60) as sock:
            barrier.wait()
            sock.sendall(f"GET /api/open HTTP/1.1\r\nHost: 127.0.0.1:{shaper.port}\r\n"
                         f"X-Hydroqft-Token: {shaper.token}\r\nConnection: close\r\n\r\n"
                         .encode())
            data = b""
            while chunk := sock.recv(65536):
                data += chunk
            return int(data.split(b" ")[1])

    with ThreadPoolExecutor(24) as ex:
        codes = list(ex.map(one, range(24)))
    assert codes == [200] * 24
    assert S.WORKERS < 24 <= S.BACKLOG


def test_nothing_on_the_terminal(shaper, capfd, monkeypatch):
    monkeypatch.setattr(S._Handler, "timeout", 0.3)
    _raw(shaper, _post(shaper, "evaluate", b"{", length=50))
    with socket.create_connection(("127.0.0.1", shaper.port), timeout=5) as sock:
        sock.sendall(b"GARBAGE\r\n\r\n")
        sock.recv(100)
    with socket.create_connection(("127.0.0.1", shaper.port), timeout=5) as sock:
        sock.sendall(b"POST /api/evaluate HTTP/1.1\r\n")   # then silence: a timeout
        time.sleep(0.6)
    time.sleep(0.3)
    err = capfd.readouterr().err
    assert "Traceback" not in err and err == "", err
