"""Serving the projector view in a browser (textual-serve starts one viewer per browser tab).

Loopback only by default. On the network (`public`) a one-time token guards it: the first
request that brings `?token=...` gets a random session cookie and the token is spent, so the
link printed on the teacher's laptop opens one projector and nothing else can join; a reload of
that tab keeps working through its cookie. Static files (the page's JS/CSS) are not guarded.
"""

from __future__ import annotations

import ipaddress
import secrets
from typing import Any, Awaitable, Callable

COOKIE = "shakebot_projector"
OPEN = "/static/"          # the page's JS/CSS; every other path is guarded


def missing_server() -> str | None:
    """Why --serve cannot run here (textual-serve not installed), or None."""
    import importlib.util

    if importlib.util.find_spec("textual_serve") is None:
        return "--serve needs textual-serve: pip install 'shakebot[projector]'"
    return None


def is_loopback(host: str) -> bool:
    if host in ("localhost", ""):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class OneTimeToken:
    """check(query_token, cookie) -> (allowed, cookie to set or None)."""

    def __init__(self, token: str | None = None) -> None:
        self.token: str | None = token or secrets.token_urlsafe(16)
        self.sessions: set[str] = set()

    def check(self, query_token: str | None, cookie: str | None, *, spend: bool = True) -> tuple[bool, str | None]:
        """spend=False (a HEAD, a link preview's probe): the token is right but stays unspent."""
        if cookie and any(secrets.compare_digest(cookie, s) for s in self.sessions):
            return True, None
        if self.token is not None and query_token and secrets.compare_digest(query_token, self.token):
            if not spend:
                return True, None
            self.token = None                       # spent: one projector per printed link
            session = secrets.token_urlsafe(24)
            self.sessions.add(session)
            return True, session
        return False, None


def token_middleware(guard: OneTimeToken) -> Any:
    """An aiohttp middleware refusing guarded paths without the token or its session cookie."""
    from aiohttp import web

    @web.middleware
    async def check(request: web.Request, handler: Callable[[web.Request], Awaitable[web.StreamResponse]]
                    ) -> web.StreamResponse:
        if request.path.startswith(OPEN) and ".." not in request.path:
            return await handler(request)
        ok, new_cookie = guard.check(request.query.get("token"), request.cookies.get(COOKIE),
                                     spend=request.method == "GET")
        if not ok:
            return web.Response(status=403, text="shakebot projector: this link needs its one-time token "
                                "(printed by `shakebot projector --serve --public`); a used token "
                                "works only in the browser that used it first\n")
        response = await handler(request)
        if new_cookie is not None:
            response.set_cookie(COOKIE, new_cookie, httponly=True, samesite="Strict")
        return response

    return check


def origin_middleware() -> Any:
    """The websocket only for pages served here: a page elsewhere (another site the teacher has
    open, a DNS-rebinding page) has another Origin, and each websocket starts a viewer process."""
    from urllib.parse import urlsplit

    from aiohttp import web

    @web.middleware
    async def check(request: web.Request, handler: Callable[[web.Request], Awaitable[web.StreamResponse]]
                    ) -> web.StreamResponse:
        origin = request.headers.get("Origin")
        if request.path.startswith("/ws") and origin is not None and urlsplit(origin).netloc != request.host:
            return web.Response(status=403, text="shakebot projector: the view opens only from its own page\n")
        return await handler(request)

    return check


def make_server(command: str, *, host: str, port: int, guard: OneTimeToken | None) -> Any:
    """A textual_serve Server for `command` whose page builds its websocket URL from the address
    the browser used (so a network address works), with the token guard when given."""
    from textual_serve.server import Server

    class ProjectorServer(Server):  # type: ignore[misc]
        async def _make_app(self) -> Any:
            app = await super()._make_app()
            app.middlewares.append(origin_middleware())
            if guard is not None:
                app.middlewares.append(token_middleware(guard))
            return app

        async def handle_index(self, request: Any) -> Any:
            self.public_url = f"{request.scheme}://{request.host}"   # no await before it is read
            return await super().handle_index(request)

    return ProjectorServer(command, host=host, port=port, title="Shakebot projector")
