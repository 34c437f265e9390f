"""The labelling web page: a Starlette app served by uvicorn in a thread of the human node.

The web thread never touches rclpy (rclpy futures completed off the executor thread deadlock
some executors). Answers go to the node through `WebServer.answers`, a thread-safe queue that a
node timer drains; the node's verdict comes back on a concurrent.futures.Future. The node hands
the page's state over with `publish`, and every open page gets it at once by Server-Sent Events.

Access (`Guard`, `post_answer`, `post_withdraw`): bound to anything other than loopback, the
page requires a token on every request (query parameter `token` or header `X-Prefmpc-Token`);
bound to loopback without a token, it answers only requests whose Host is a loopback name (no
DNS rebinding). An answer or a withdrawal is taken only by POST, as JSON, from the page's own
origin (Origin or Referer), at most `MAX_BODY` bytes, with exactly the fields the page sends.
Every refusal is a JSON `{"accepted": false, "reason": ...}` with its HTTP status.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import hmac
import html
import ipaddress
import json
import queue
import re
import secrets
import threading
import time
import urllib.parse
from importlib import resources
from pathlib import Path

import uvicorn
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, JSONResponse, StreamingResponse
from starlette.routing import Route
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from prefmpc_human.frontends import ANSWER_WAIT, InboxAnswer, InboxItem, InboxWithdrawal, LabelView
from prefmpc_human.palette import palette
from prefmpc_human.pending import CHOICES, MAX_COMMENT, MAX_QUERY_ID

STATIC = Path(str(resources.files("prefmpc_human") / "static"))
MAX_BODY = 4096  # bytes of an answer request
ANSWER_FIELDS = {"query_id", "choice", "comment"}
WITHDRAW_FIELDS = {"query_id", "comment"}
TOKEN_PARAM, TOKEN_HEADER = "token", "x-prefmpc-token"
TOKEN_FORM = re.compile(r"[A-Za-z0-9_-]{16,128}")
MAX_CONNECTIONS = 64  # open connections (event streams included) the server accepts at once
STOP_WAIT = 1  # seconds the server lets open requests finish when the node stops
# on every response: no caching (state, token), no Referer (the token is in the URL), no framing
SECURITY_HEADERS = [
    (b"cache-control", b"no-store"),
    (b"referrer-policy", b"no-referrer"),
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"content-security-policy", b"frame-ancestors 'none'"),
]


def is_loopback(host: str) -> bool:
    """True for `localhost` and loopback addresses (127.0.0.0/8, ::1); any other name is not."""
    name = host.strip().strip("[]").lower()
    if name in ("localhost", "localhost."):
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    """A fresh random token for the page (URL-safe, 192 bits)."""
    return secrets.token_urlsafe(24)


def check_token(token: str) -> str:
    """`token` if it is usable (16-128 characters of A-Z a-z 0-9 _ -), else ValueError."""
    if not TOKEN_FORM.fullmatch(token):
        raise ValueError("the page's token must be 16-128 characters of A-Z a-z 0-9 _ -")
    return token


class RefusedError(Exception):
    """A request refused, with its HTTP status and the reason shown to the client."""

    def __init__(self, status: int, reason: str) -> None:
        super().__init__(reason)
        self.status, self.reason = status, reason

    def response(self) -> JSONResponse:
        return JSONResponse({"accepted": False, "reason": self.reason}, status_code=self.status)


def _host_name(host_header: str) -> str:
    """The name part of a Host header (`[::1]:80` -> `::1`, `a:80` -> `a`)."""
    if host_header.startswith("["):
        return host_header[1 : host_header.find("]")] if "]" in host_header else host_header
    return host_header.rsplit(":", 1)[0] if host_header.count(":") == 1 else host_header


class Guard:
    """ASGI middleware in front of every route: the token or the loopback Host check, and the
    security headers on every response."""

    def __init__(self, app: ASGIApp, token: str | None) -> None:
        self.app, self.token = app, token

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_secured(message: Message) -> None:
            if message["type"] == "http.response.start":
                message["headers"] = [*message.get("headers", []), *SECURITY_HEADERS]
            await send(message)

        try:
            self.check(Request(scope))
        except RefusedError as refusal:
            await refusal.response()(scope, receive, send_secured)
            return
        await self.app(scope, receive, send_secured)

    def check(self, request: Request) -> None:
        if self.token is None:
            if not is_loopback(_host_name(request.headers.get("host", ""))):
                raise RefusedError(403, "the page is served on loopback only: wrong Host")
            return
        given = request.query_params.get(TOKEN_PARAM) or request.headers.get(TOKEN_HEADER)
        if given is None:
            raise RefusedError(401, "a token is required (?token=... or X-Prefmpc-Token)")
        if not hmac.compare_digest(given.encode(), self.token.encode()):
            raise RefusedError(403, "wrong token")


def same_origin(request: Request) -> None:
    """Refuse a request that a browser sent from another origin (CSRF), or did not say whence."""
    own = f"{request.url.scheme}://{request.headers.get('host', '')}"
    site = request.headers.get("sec-fetch-site")
    if site is not None and site not in ("same-origin", "none"):
        raise RefusedError(403, f"cross-origin request refused (Sec-Fetch-Site: {site})")
    origin = request.headers.get("origin")
    if origin is None and "referer" in request.headers:
        parts = urllib.parse.urlsplit(request.headers["referer"])
        origin = f"{parts.scheme}://{parts.netloc}"
    if origin is None:
        raise RefusedError(403, "a request needs an Origin (or Referer) header of the page")
    if origin != own:
        raise RefusedError(403, f"cross-origin request refused (Origin {origin!r}, not {own!r})")


async def read_body(request: Request) -> bytes:
    """The request body, refused beyond MAX_BODY bytes (declared or streamed)."""
    declared = request.headers.get("content-length")
    if declared is not None and (not declared.isdigit() or int(declared) > MAX_BODY):
        raise RefusedError(413, f"request body over {MAX_BODY} bytes")
    body = b""
    async for chunk in request.stream():
        body += chunk
        if len(body) > MAX_BODY:
            raise RefusedError(413, f"request body over {MAX_BODY} bytes")
    return body


def _parse_object(body: bytes, fields: set[str]) -> tuple[dict, str, str]:
    """The JSON object of a request with only `fields`, its query_id and comment, or
    RefusedError(400) with the reason."""
    try:
        data = json.loads(body)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RefusedError(400, f"the body is not JSON: {exc}") from None
    if not isinstance(data, dict):
        raise RefusedError(400, "the body must be a JSON object")
    if unknown := sorted(set(data) - fields):
        raise RefusedError(400, f"unknown fields {unknown}")
    query_id, comment = data.get("query_id"), data.get("comment", "")
    if not isinstance(query_id, str) or not 0 < len(query_id) <= MAX_QUERY_ID:
        raise RefusedError(400, f"query_id must be a string of 1-{MAX_QUERY_ID} characters")
    if not isinstance(comment, str) or len(comment) > MAX_COMMENT:
        raise RefusedError(400, f"comment must be a string of at most {MAX_COMMENT} characters")
    return data, query_id, comment


def parse_answer(body: bytes) -> tuple[str, str, str]:
    """query_id, choice, comment of an answer request, or RefusedError(400) with the reason."""
    data, query_id, comment = _parse_object(body, ANSWER_FIELDS)
    choice = data.get("choice")
    if choice not in CHOICES:
        raise RefusedError(400, f"choice must be one of {list(CHOICES)}")
    return query_id, choice, comment


def parse_withdrawal(body: bytes) -> tuple[str, str]:
    """query_id, comment of a withdrawal request, or RefusedError(400) with the reason."""
    _, query_id, comment = _parse_object(body, WITHDRAW_FIELDS)
    return query_id, comment


def plotly_js() -> Path:
    """plotly.js as bundled in the plotly wheel: served locally, no CDN."""
    return Path(str(resources.files("plotly") / "package_data" / "plotly.min.js"))


async def read_json(request: Request, what: str) -> bytes:
    """The body of a POST the page sent (`what`: "an answer", ...): same origin, JSON, within
    MAX_BODY; else RefusedError."""
    same_origin(request)
    content_type = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if content_type != "application/json":
        raise RefusedError(415, f"{what} must be sent as application/json")
    return await read_body(request)


async def verdict_of(answers: queue.SimpleQueue, item: InboxItem) -> tuple[bool, str]:
    """Hand `item` to the node and return its verdict (or that none came in time)."""
    answers.put(item)
    try:
        return await asyncio.wait_for(asyncio.wrap_future(item.verdict), ANSWER_WAIT)
    except TimeoutError:
        return False, f"the node did not decide within {ANSWER_WAIT} s"


def make_app(state: LabelView, answers: queue.SimpleQueue, token: str | None = None) -> ASGIApp:
    """The page, plotly.js, the state as JSON, its live stream, and the answer and withdrawal
    endpoints, behind the Guard (`token`: required on every request; None: loopback Host
    only)."""
    token_query = "" if token is None else f"?{TOKEN_PARAM}={urllib.parse.quote(token)}"
    colours = palette()
    fills = {
        "token_query": html.escape(token_query),
        "palette": json.dumps(colours),
        **{role: str(colours[role]) for role in ("focus", "text", "withdrawn", "background")},
    }
    page = (STATIC / "index.html").read_text()
    for name, value in fills.items():
        page = page.replace(f"{{{{{name}}}}}", value)

    async def index(request: Request) -> HTMLResponse:
        return HTMLResponse(page)

    async def app_js(request: Request) -> FileResponse:
        return FileResponse(STATIC / "app.js", media_type="text/javascript")

    async def plotly(request: Request) -> FileResponse:
        return FileResponse(plotly_js(), media_type="text/javascript")

    async def get_state(request: Request) -> JSONResponse:
        return JSONResponse(state.get())

    async def events(request: Request) -> StreamingResponse:
        async def stream():
            current = state.get()
            while True:
                yield f"data: {json.dumps(current)}\n\n"
                current = await state.changed(current["version"])

        return StreamingResponse(stream(), media_type="text/event-stream")

    async def post_answer(request: Request) -> JSONResponse:
        try:
            query_id, choice, comment = parse_answer(await read_json(request, "an answer"))
        except RefusedError as refusal:
            return refusal.response()
        verdict: concurrent.futures.Future = concurrent.futures.Future()
        item = InboxAnswer(query_id, choice, comment, "human:web", verdict)
        accepted, reason = await verdict_of(answers, item)
        return JSONResponse({"accepted": accepted, "reason": reason})

    async def post_withdraw(request: Request) -> JSONResponse:
        """Take back an answer: the node asks the learner, which owns the labels; the reply
        says whether it took it, and the id its pair is asked again as."""
        try:
            query_id, comment = parse_withdrawal(await read_json(request, "a withdrawal"))
        except RefusedError as refusal:
            return refusal.response()
        verdict: concurrent.futures.Future = concurrent.futures.Future()
        item = InboxWithdrawal(query_id, comment, "human:web", verdict)
        accepted, detail = await verdict_of(answers, item)
        if accepted:
            return JSONResponse({"accepted": True, "reason": "", "requery_id": detail})
        return JSONResponse({"accepted": False, "reason": detail})

    app = Starlette(
        routes=[
            Route("/", index),
            Route("/app.js", app_js),
            Route("/plotly.min.js", plotly),
            Route("/api/state", get_state),
            Route("/api/events", events),
            Route("/api/answer", post_answer, methods=["POST"]),
            Route("/api/withdraw", post_withdraw, methods=["POST"]),
        ]
    )
    return Guard(app, token)


class WebServer:
    """uvicorn serving the page on `host:port` (port 0: any free one) in a daemon thread.

    `token`: required on every request; None only on loopback (ValueError otherwise)."""

    def __init__(
        self,
        state: LabelView,
        answers: queue.SimpleQueue,
        host: str,
        port: int,
        token: str | None = None,
    ):
        if token is None and not is_loopback(host):
            raise ValueError(f"the page on {host!r} (not loopback) needs a token")
        self.token = None if token is None else check_token(token)
        config = uvicorn.Config(
            make_app(state, answers, self.token),
            host=host,
            port=port,
            log_level="warning",
            lifespan="off",
            limit_concurrency=MAX_CONNECTIONS,
            timeout_graceful_shutdown=STOP_WAIT,  # an open page's event stream never ends
        )
        self.server = uvicorn.Server(config)  # in a thread it leaves signals to the node
        self.thread = threading.Thread(target=self.server.run, name="prefmpc-web", daemon=True)
        self.host = host

    def start(self, timeout: float = 10.0) -> str:
        """Start serving and return the page's URL once the socket listens."""
        self.thread.start()
        deadline = time.monotonic() + timeout
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError(f"the web page did not start on {self.host} (see the log)")
            time.sleep(0.01)
        port = self.server.servers[0].sockets[0].getsockname()[1]
        host = f"[{self.host}]" if ":" in self.host else self.host
        query = "" if self.token is None else f"?{TOKEN_PARAM}={self.token}"
        return f"http://{host}:{port}/{query}"

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=5.0)
