"""Access to the labelling page, with a real HTTP client against the real server: beyond
loopback every request needs the token; answers only by POST, JSON, same origin, size-limited,
validated; each refusal has its status and reason, and no refused answer reaches the node."""

from __future__ import annotations

import http.client
import json
import queue
import threading
import urllib.parse

import pytest

from human_helpers import human_node
from prefmpc_human.frontends import InboxWithdrawal, LabelView
from prefmpc_human.web import (
    MAX_BODY,
    MAX_COMMENT,
    WebServer,
    check_token,
    is_loopback,
)

TOKEN = "t0ken-for-the-tests-0123456789"


class Page:
    """A started WebServer whose answers a thread accepts, and an HTTP client for it."""

    def __init__(self, host: str = "127.0.0.1", token: str | None = None) -> None:
        self.answers: queue.SimpleQueue = queue.SimpleQueue()
        self.taken: list = []
        self.server = WebServer(LabelView(), self.answers, host, 0, token)
        self.url = self.server.start()
        self.port = urllib.parse.urlsplit(self.url).port
        self.origin = f"http://127.0.0.1:{self.port}"
        self.thread = threading.Thread(target=self.accept, daemon=True)
        self.thread.start()

    def accept(self) -> None:
        while (item := self.answers.get()) is not None:
            self.taken.append(item)
            item.verdict.set_result((True, ""))

    def request(self, method: str, path: str, body=None, headers=None, chunked: bool = False):
        """(status, headers, body) of one request to 127.0.0.1 (Host as given in headers)."""
        connection = http.client.HTTPConnection("127.0.0.1", self.port, timeout=10)
        try:
            connection.request(method, path, body=body, headers=headers or {}, **(
                {"encode_chunked": True} if chunked else {}
            ))  # fmt: skip
            response = connection.getresponse()
            return response.status, dict(response.getheaders()), response.read()
        finally:
            connection.close()

    def answer(self, data, headers=None, path: str = "/api/answer"):
        """POST an answer the way the page does (JSON, own Origin), `headers` overriding."""
        body = data if isinstance(data, bytes) else json.dumps(data).encode()
        sent = {"Content-Type": "application/json", "Origin": self.origin, **(headers or {})}
        return self.request("POST", path, body, {k: v for k, v in sent.items() if v is not None})

    def close(self) -> None:
        self.answers.put(None)
        self.server.stop()


@pytest.fixture
def local_page():
    page = Page()
    yield page
    page.close()


@pytest.fixture
def token_page():
    page = Page(token=TOKEN)
    yield page
    page.close()


def _reason(body: bytes) -> str:
    reply = json.loads(body)
    assert reply["accepted"] is False
    return reply["reason"]


GOOD = {"query_id": "q1", "choice": "second", "comment": "settles sooner"}


def test_loopback_without_token_serves_loopback_hosts_only(local_page):
    assert local_page.url == f"http://127.0.0.1:{local_page.port}/"
    status, headers, body = local_page.request("GET", "/")
    assert status == 200
    assert b'src="/app.js"' in body
    assert b"{{token_query}}" not in body
    assert headers["referrer-policy"] == "no-referrer"
    assert headers["x-frame-options"] == "DENY"
    assert headers["cache-control"] == "no-store"
    host = {"Host": f"localhost:{local_page.port}"}
    assert local_page.request("GET", "/api/state", headers=host)[0] == 200
    # a name that resolves to 127.0.0.1 (DNS rebinding) is not loopback to the page
    status, _, body = local_page.request(
        "GET", "/api/state", headers={"Host": f"evil.example:{local_page.port}"}
    )
    assert (status, _reason(body)) == (403, "the page is served on loopback only: wrong Host")


@pytest.mark.parametrize("path", ["/", "/app.js", "/plotly.min.js", "/api/state", "/api/events"])
def test_with_a_token_every_request_without_it_is_refused(token_page, path):
    status, headers, body = token_page.request("GET", path)
    assert status == 401
    assert _reason(body) == "a token is required (?token=... or X-Prefmpc-Token)"
    assert headers["referrer-policy"] == "no-referrer"
    status, _, body = token_page.request("GET", f"{path}?token=wrong-token-0123456789")
    assert (status, _reason(body)) == (403, "wrong token")
    status, _, body = token_page.request("GET", path, headers={"X-Prefmpc-Token": "x" + TOKEN})
    assert (status, _reason(body)) == (403, "wrong token")
    status, _, body = token_page.answer(GOOD, path=f"/api/answer?token={TOKEN[:-1]}")
    assert (status, _reason(body)) == (403, "wrong token")
    assert token_page.taken == []


def test_with_the_token_the_page_works_by_query_or_header(token_page):
    assert token_page.url.endswith(f"/?token={TOKEN}")
    status, _, body = token_page.request("GET", f"/?token={TOKEN}")
    assert status == 200
    # the page hands the token on to its scripts (and app.js to its requests)
    assert f'src="/app.js?token={TOKEN}"'.encode() in body
    assert f'src="/plotly.min.js?token={TOKEN}"'.encode() in body
    assert token_page.request("GET", f"/app.js?token={TOKEN}")[0] == 200
    status, _, body = token_page.request("GET", "/api/state", headers={"X-Prefmpc-Token": TOKEN})
    assert status == 200
    assert json.loads(body)["version"] == 0
    status, _, body = token_page.answer(GOOD, headers={"X-Prefmpc-Token": TOKEN})
    assert (status, json.loads(body)) == (200, {"accepted": True, "reason": ""})
    [taken] = token_page.taken
    assert (taken.query_id, taken.choice, taken.comment, taken.source) == (
        "q1",
        "second",
        "settles sooner",
        "human:web",
    )


OVERSIZE = {"query_id": "q1", "choice": "first", "comment": "x" * MAX_BODY}
REFUSALS = {
    "GET": ("GET", None, {}, 405, None),
    "PUT": ("PUT", GOOD, {}, 405, None),
    "no Origin": ("POST", GOOD, {"Origin": None}, 403, "a request needs an Origin"),
    "other Origin": ("POST", GOOD, {"Origin": "http://evil.example"}, 403, "cross-origin"),
    "other Referer": (
        "POST", GOOD, {"Origin": None, "Referer": "http://evil.example/x"}, 403, "cross-origin"
    ),
    "Sec-Fetch-Site": ("POST", GOOD, {"Sec-Fetch-Site": "cross-site"}, 403, "cross-origin"),
    "text/plain": ("POST", GOOD, {"Content-Type": "text/plain"}, 415, "an answer must be sent"),
    "form": (
        "POST", b"query_id=q1&choice=first",
        {"Content-Type": "application/x-www-form-urlencoded"}, 415, "an answer must be sent",
    ),
    "too large": ("POST", OVERSIZE, {}, 413, f"request body over {MAX_BODY} bytes"),
    "not JSON": ("POST", b"{query_id: q1", {}, 400, "the body is not JSON"),
    "not UTF-8": ("POST", b"\xff\xfe", {}, 400, "the body is not JSON"),
    "array": ("POST", [GOOD], {}, 400, "the body must be a JSON object"),
    "unknown field": ("POST", {**GOOD, "admin": True}, {}, 400, "unknown fields ['admin']"),
    "no query_id": ("POST", {"choice": "first"}, {}, 400, "query_id must be a string"),
    "empty query_id": ("POST", {**GOOD, "query_id": ""}, {}, 400, "query_id must be a string"),
    "huge query_id": ("POST", {**GOOD, "query_id": "q" * 300}, {}, 400, "query_id must be"),
    "numeric query_id": ("POST", {**GOOD, "query_id": 3}, {}, 400, "query_id must be a string"),
    "bad choice": ("POST", {**GOOD, "choice": "left"}, {}, 400, "choice must be one of"),
    "choice number": ("POST", {**GOOD, "choice": 0}, {}, 400, "choice must be one of"),
    "comment type": ("POST", {**GOOD, "comment": ["a"]}, {}, 400, "comment must be a string"),
    "long comment": (
        "POST", {**GOOD, "comment": "c" * (MAX_COMMENT + 1)}, {}, 400, "comment must be"
    ),
}  # fmt: skip


@pytest.mark.parametrize("case", REFUSALS, ids=list(REFUSALS))
@pytest.mark.parametrize("fixture", ["local_page", "token_page"])
def test_each_bad_answer_request_is_refused_with_its_reason(request, fixture, case):
    page = request.getfixturevalue(fixture)
    method, data, headers, status, reason = REFUSALS[case]
    if page.server.token:
        headers = {**headers, "X-Prefmpc-Token": TOKEN}
    if method == "POST":
        got, _, body = page.answer(data, headers)
    else:
        body_bytes = None if data is None else json.dumps(data).encode()
        got, _, body = page.request(method, "/api/answer", body_bytes, headers)
    assert got == status
    if reason is not None:
        assert _reason(body).startswith(reason)
    assert page.taken == []
    # the page is still up and takes a good answer after the refusal
    extra = {"X-Prefmpc-Token": TOKEN} if page.server.token else {}
    assert page.answer(GOOD, extra)[0] == 200


def test_a_streamed_body_over_the_limit_is_refused(local_page):
    chunks = (b"x" * 1024 for _ in range(8))
    status, _, body = local_page.request(
        "POST",
        "/api/answer",
        chunks,
        {"Content-Type": "application/json", "Origin": local_page.origin},
        chunked=True,
    )
    assert (status, _reason(body)) == (413, f"request body over {MAX_BODY} bytes")
    assert local_page.taken == []


def test_binding_beyond_loopback_needs_a_token():
    with pytest.raises(ValueError, match="needs a token"):
        WebServer(LabelView(), queue.SimpleQueue(), "0.0.0.0", 0)
    for bad in ("short", "has space in it 0123", "x" * 129):
        with pytest.raises(ValueError, match="16-128 characters"):
            check_token(bad)
    assert [is_loopback(h) for h in ("127.0.0.1", "127.3.0.1", "::1", "[::1]", "localhost")] == [
        True
    ] * 5
    assert [is_loopback(h) for h in ("0.0.0.0", "::", "192.168.1.4", "example.org", "")] == [
        False
    ] * 5


def test_the_node_on_all_interfaces_makes_a_token_and_requires_it(ros_context, tmp_path):
    node = human_node(ros_context, tmp_path / "q.jsonl", web=True, host="0.0.0.0")
    try:
        parts = urllib.parse.urlsplit(node.url)
        token = urllib.parse.parse_qs(parts.query)["token"][0]
        assert len(token) >= 32
        connection = http.client.HTTPConnection("127.0.0.1", parts.port, timeout=10)
        for path, status in (("/api/state", 401), (f"/api/state?token={token}", 200)):
            connection.request("GET", path)
            response = connection.getresponse()
            response.read()
            assert response.status == status
        connection.close()
    finally:
        node.destroy_node()


WITHDRAWAL = {"query_id": "q1", "comment": "misclick"}
WITHDRAW_REFUSALS = {
    "other Origin": (WITHDRAWAL, {"Origin": "http://evil.example"}, 403, "cross-origin"),
    "text/plain": (WITHDRAWAL, {"Content-Type": "text/plain"}, 415, "a withdrawal must be sent"),
    "a choice": ({**WITHDRAWAL, "choice": "first"}, {}, 400, "unknown fields ['choice']"),
    "no query_id": ({"comment": "x"}, {}, 400, "query_id must be a string"),
    "long comment": ({"query_id": "q1", "comment": "c" * (MAX_COMMENT + 1)}, {}, 400, "comment"),
}


@pytest.mark.parametrize("case", WITHDRAW_REFUSALS, ids=list(WITHDRAW_REFUSALS))
def test_a_bad_withdrawal_request_is_refused_with_its_reason_and_a_good_one_taken(local_page, case):
    data, headers, status, reason = WITHDRAW_REFUSALS[case]
    got, _, body = local_page.answer(data, headers, path="/api/withdraw")
    assert (got, _reason(body)[: len(reason)]) == (status, reason)
    assert local_page.taken == []
    status, _, body = local_page.answer(WITHDRAWAL, path="/api/withdraw")
    assert (status, json.loads(body)) == (200, {"accepted": True, "reason": "", "requery_id": ""})
    [taken] = local_page.taken
    assert isinstance(taken, InboxWithdrawal)
    assert (taken.query_id, taken.comment, taken.source) == ("q1", "misclick", "human:web")
