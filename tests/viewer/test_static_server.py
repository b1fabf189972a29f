"""The viewer test's file server answers as a browser app reading an MCAP file needs: CORS on
every answer, byte ranges with 206 (RFC 9110 section 14), 416 for a range past the end."""

from __future__ import annotations

import urllib.error
import urllib.request

import pytest
from viewer.static_server import serve

DATA = bytes(range(256)) * 4  # 1024 bytes


def get(url: str, range_: str | None = None) -> tuple[int, dict[str, str], bytes]:
    req = urllib.request.Request(url, headers={"Range": range_} if range_ else {})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as exc:
        return exc.code, dict(exc.headers), exc.read()


@pytest.fixture
def base(tmp_path):
    (tmp_path / "run.mcap").write_bytes(DATA)
    with serve(tmp_path) as url:
        yield url


def test_whole_file_with_cors_and_accept_ranges(base):
    status, headers, body = get(f"{base}/run.mcap")
    assert (status, body) == (200, DATA)
    assert headers["Access-Control-Allow-Origin"] == "*"
    assert headers["Accept-Ranges"] == "bytes"
    assert "Accept-Ranges" in headers["Access-Control-Expose-Headers"]


def test_ranges_are_answered_with_206_and_their_bytes(base):
    status, headers, body = get(f"{base}/run.mcap", "bytes=8-15")
    assert (status, body) == (206, DATA[8:16])
    assert headers["Content-Range"] == "bytes 8-15/1024"
    status, headers, body = get(f"{base}/run.mcap", "bytes=-8")  # the last 8 bytes
    assert (status, body, headers["Content-Range"]) == (206, DATA[-8:], "bytes 1016-1023/1024")
    status, headers, body = get(f"{base}/run.mcap", "bytes=1000-")
    assert (status, body, headers["Content-Length"]) == (206, DATA[1000:], "24")
    status, headers, _ = get(f"{base}/run.mcap", "bytes=2000-2100")
    assert (status, headers["Content-Range"]) == (416, "bytes */1024")
