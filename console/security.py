"""Who may drive the console: the checks every request passes before the application sees it.

A console starts learners and writes files, so a web page the operator happens to have open
must not be able to drive it (cross-site request forgery: a page on any site, or on another
port of this machine, can POST to 127.0.0.1), nor read it through a name of its own that it
points at this machine (DNS rebinding). The checks, in order:

- **Host**: the request's `Host` must be a name of this console: the address it listens on
  (for a loopback address also `localhost`, `127.0.0.1` and `::1`; for a wildcard address any
  IP address literal and this machine's names) or one given with `skilang serve --allow-host
  NAME`. A rebinding page's requests carry the attacker's name: refused (403), GETs included.
- **Token** (on by default when the console listens on a non-loopback address, `--token` on
  loopback): a secret made at each start. The printed URL carries it (`/?token=...`); the
  server answers that request with an HttpOnly, SameSite=Strict cookie, and every request must
  carry the cookie or `Authorization: Token ...` (401 otherwise).
- **Origin** (state-changing requests: every method but GET and HEAD): a browser names the
  page that sent a request in `Origin`; it must be the console's own origin (`http(s)://` and
  the request's own Host). `Origin: null` (a sandboxed frame, a file: page, some redirects) is
  refused. A request without `Origin` is a browser's only if `Sec-Fetch-Site` says so, which
  must then be `same-origin` (and a `Referer`, if any, the console's own); without either it
  is not a browser's (curl, scripts, the tests' HTTP client) and passes: such clients cannot be
  steered by a web page, and the token (where on) still applies to them.
- **Content-Type** (state-changing requests): `application/json`. A page can send
  `text/plain`, `multipart/form-data` or `application/x-www-form-urlencoded` to any site
  without asking (a "simple" request, no CORS preflight); `application/json` needs a
  preflight, which the console never grants (415 otherwise).

The middleware is plain ASGI so that it also guards the event streams and file responses.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import secrets
import socket
from collections.abc import Iterable
from dataclasses import dataclass, field
from urllib.parse import parse_qs, urlsplit

from starlette.types import ASGIApp, Message, Receive, Scope, Send

#: The names a loopback address answers to (a browser's Host for http://localhost:8765/).
LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
#: Methods that change nothing on the server (the console's GET routes only read).
SAFE_METHODS = frozenset({"GET", "HEAD"})
TOKEN_QUERY = "token"


def is_loopback(address: str) -> bool:
    """Whether `address` (an IP literal or a name) is this machine only."""
    name = address.strip("[]").lower()
    if name == "localhost" or name.endswith(".localhost"):
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def is_wildcard(address: str) -> bool:
    """Whether `address` listens on every interface (0.0.0.0, ::, or empty)."""
    name = address.strip("[]")
    if not name:
        return True
    try:
        return ipaddress.ip_address(name).is_unspecified
    except ValueError:
        return False


def new_token() -> str:
    """A fresh secret for one start of the console (256 bits, URL-safe)."""
    return secrets.token_urlsafe(32)


def cookie_name(port: int) -> str:
    """The token cookie's name: cookies are not kept apart by port, so two consoles on one
    machine (two ports) each keep their own."""
    return f"skilang-console-token-{port}"


def _host_name(host: str) -> str | None:
    """The name part of a Host header (`name`, `name:port`, `[v6]:port`), lowercased, without a
    trailing dot; None when it is not one."""
    host = host.strip().lower()
    if host.startswith("["):
        end = host.find("]")
        if end < 0 or (host[end + 1 :] and not host[end + 1 :].startswith(":")):
            return None
        name = host[1:end]
    elif host.count(":") == 1:
        name, _, port = host.partition(":")
        if not port.isdigit():
            return None
    elif ":" in host:
        return None  # an IPv6 literal must be bracketed in a Host header
    else:
        name = host
    name = name.removesuffix(".")
    return name or None


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class Guard:
    """What the checks accept: Host names, whether any IP literal is one (a wildcard address),
    and the token (None: no token needed)."""

    hosts: frozenset[str]
    any_ip: bool = False
    token: str | None = None
    port: int = 8765
    #: names given with --allow-host, for the refusal's hint
    extra: tuple[str, ...] = field(default=())

    @classmethod
    def for_address(
        cls,
        address: str,
        port: int,
        *,
        bound: str | None = None,
        allow_hosts: Iterable[str] = (),
        token: str | None = None,
    ) -> Guard:
        """The guard of a console listening on `address` (as given to --host; `bound`: the
        socket's own address once bound, e.g. what a name resolved to) and `port`."""
        extra = tuple(n.strip().lower().removesuffix(".") for n in allow_hosts if n.strip())
        names = {address.strip("[]").lower(), *extra}
        if bound:
            names.add(bound.strip("[]").lower())
        wildcard = is_wildcard(address)
        if wildcard or is_loopback(address) or (bound is not None and is_loopback(bound)):
            names |= LOOPBACK_NAMES
        if wildcard:  # every interface: this machine's own names too
            for name in (socket.gethostname(), socket.getfqdn()):
                if name:
                    names.add(name.lower())
        names.discard("")
        return cls(frozenset(names), wildcard, token, port, extra)

    def host_allowed(self, host: str | None) -> bool:
        name = _host_name(host) if host else None
        if name is None:
            return False
        return name in self.hosts or (self.any_ip and _is_ip(name))

    def token_matches(self, given: str | None) -> bool:
        if self.token is None:
            return True
        return given is not None and hmac.compare_digest(given.encode(), self.token.encode())


def _same_origin(origin: str, host: str) -> bool:
    """Whether the serialised origin `origin` (scheme://host[:port]) is the console's own, as
    reached through the request's Host `host` (http or https: a reverse proxy may add TLS)."""
    try:
        parts = urlsplit(origin)
    except ValueError:
        return False
    if parts.scheme not in ("http", "https") or not parts.netloc or parts.path not in ("", "/"):
        return False
    default = ":80" if parts.scheme == "http" else ":443"
    return parts.netloc.lower().removesuffix(default) == host.strip().lower().removesuffix(default)


class GuardMiddleware:
    """Applies `Guard` to every HTTP request before `app` sees it (see the module's words)."""

    def __init__(self, app: ASGIApp, guard: Guard) -> None:
        self.app, self.guard = app, guard

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = _headers(scope)
        method = scope["method"].upper()
        host = headers.get("host")
        if not self.guard.host_allowed(host):
            why = (
                f"host: {host[:100]!r} is not a name of this console (serve with --allow-host "
                "NAME to add one)"
                if host
                else "host: the request names no Host"
            )
            await _refuse(scope, send, 403, "host", why)
            return
        set_cookie = False
        if self.guard.token is not None:
            query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
            # a token in the URL only on GET/HEAD: what a browser opens from the printed URL
            in_url = (query.get(TOKEN_QUERY) or [None])[0] if method in SAFE_METHODS else None
            in_cookie = _cookie(headers.get("cookie"), cookie_name(self.guard.port))
            given = (_authorization_token(headers.get("authorization")), in_cookie, in_url)
            if not any(self.guard.token_matches(t) for t in given if t is not None):
                await _refuse(
                    scope,
                    send,
                    401,
                    "token",
                    "token: this console needs its token: open the URL `skilang serve` printed "
                    "(…/?token=…), or send `Authorization: Token …`",
                )
                return
            # the page opened from the printed URL: from now on the cookie carries the token
            set_cookie = (
                in_url is not None
                and self.guard.token_matches(in_url)
                and (in_cookie is None or not self.guard.token_matches(in_cookie))
            )
        if method not in SAFE_METHODS:
            cross = _cross_origin(headers, host or "")
            if cross is not None:
                await _refuse(scope, send, 403, "origin", f"origin: {cross}")
                return
            kind = headers.get("content-type", "").split(";")[0].strip().lower()
            if kind != "application/json":
                await _refuse(
                    scope,
                    send,
                    415,
                    "content-type",
                    "Content-Type: a state-changing request must be application/json",
                )
                return
        if not set_cookie:
            await self.app(scope, receive, send)
            return
        assert self.guard.token is not None
        cookie = (
            f"{cookie_name(self.guard.port)}={self.guard.token}; Path=/; HttpOnly; SameSite=Strict"
        ).encode("latin-1")

        async def send_with_cookie(message: Message) -> None:
            if message["type"] == "http.response.start":
                message = {**message, "headers": [*message["headers"], (b"set-cookie", cookie)]}
            await send(message)

        await self.app(scope, receive, send_with_cookie)


def _cross_origin(headers: dict[str, str], host: str) -> str | None:
    """Why a state-changing request does not come from the console's own page, or None."""
    origin = headers.get("origin")
    if origin is not None:
        if origin.strip().lower() == "null":
            return "Origin: null (a sandboxed or local page) is refused"
        if not _same_origin(origin, host):
            return f"a page of {origin[:100]!r} cannot drive this console"
        return None
    site = headers.get("sec-fetch-site")
    if site is not None and site.strip().lower() != "same-origin":
        return f"a {site[:30]!r} request cannot drive this console (Sec-Fetch-Site)"
    referer = headers.get("referer")
    if referer is not None:
        try:
            parts = urlsplit(referer)
        except ValueError:
            return "the Referer is not a URL"
        if not _same_origin(f"{parts.scheme}://{parts.netloc}", host):
            return "a page of another origin cannot drive this console (Referer)"
    return None


def _headers(scope: Scope) -> dict[str, str]:
    """The request's headers by lowercased name (the first of repeated ones, except Cookie,
    whose values are joined as one header)."""
    out: dict[str, str] = {}
    for raw_name, raw_value in scope.get("headers", []):
        name, value = raw_name.decode("latin-1").lower(), raw_value.decode("latin-1")
        if name == "cookie" and name in out:
            out[name] += "; " + value
        else:
            out.setdefault(name, value)
    return out


def _authorization_token(value: str | None) -> str | None:
    if value is None:
        return None
    scheme, _, credentials = value.strip().partition(" ")
    return credentials.strip() if scheme.lower() == "token" and credentials.strip() else None


def _cookie(value: str | None, name: str) -> str | None:
    """The value of cookie `name` in a Cookie header. Parsed by hand: http.cookies stops at
    the first cookie it finds malformed, and every local web app's cookies for 127.0.0.1 come
    along in this header."""
    for item in (value or "").split(";"):
        key, sep, got = item.partition("=")
        if sep and key.strip() == name:
            return got.strip().strip('"')
    return None


async def _refuse(scope: Scope, send: Send, status: int, what: str, message: str) -> None:
    """The console's error shape (`{"error", "field"}`, `field` naming the header or check
    `what`); other paths (the page) get the message as text, which a browser shows as is."""
    if scope.get("path", "/").startswith("/api/"):
        body = json.dumps({"error": message, "field": what}).encode()
        kind = b"application/json"
    else:
        body = (message + "\n").encode()
        kind = b"text/plain; charset=utf-8"
    headers: list[tuple[bytes, bytes]] = [
        (b"content-type", kind),
        (b"content-length", str(len(body)).encode()),
        (b"cache-control", b"no-store"),
        (b"x-content-type-options", b"nosniff"),  # the text echoes the Host: never HTML
    ]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})
