"""The request checks of every viser page (web_guard), on real requests to a real server."""

from __future__ import annotations

import http.client

import pytest
from websockets.datastructures import Headers
from websockets.http11 import Request

from inspector.errors import InputError
from inspector.views.web_guard import GuardPolicy, parse_cookies, serve_viser


def _req(path: str = "/", **headers: str) -> Request:
    return Request(path, Headers({k.replace("_", "-"): v for k, v in headers.items()}))


def test_cookie_parser_skips_malformed_foreign_cookies() -> None:
    header = 'a="b; hmd_token_8092=abc; broken; =x; c=d"; e ; f=1=2'
    got = parse_cookies(header)
    assert ("hmd_token_8092", "abc") in got and ("f", "1=2") in got
    assert all(name for name, _ in got)


def test_host_rules() -> None:
    loop = GuardPolicy("127.0.0.1", 8092)
    assert loop.host_ok("127.0.0.1:8092") and loop.host_ok("localhost:8092")
    assert loop.host_ok("[::1]:8092")
    for bad in ("127.0.0.1:8093", "evil.example:8092", "192.168.1.5:8092", "", None, "a:b:c"):
        assert not loop.host_ok(bad), bad
    lan = GuardPolicy("0.0.0.0", 8092)
    assert lan.host_ok("192.168.1.5:8092") and not lan.host_ok("rebound.example:8092")
    gated = GuardPolicy("0.0.0.0", 8092, token="t0ken-t0ken")
    assert gated.host_ok("labpc.example:8092")  # any name: the cookie is bound to it


def test_token_redirect_keeps_the_other_query_and_sets_an_hmac_cookie() -> None:
    p = GuardPolicy("127.0.0.1", 8092, token="t0ken-t0ken")
    r = p.check(_req("/?x=1&token=t0ken-t0ken&y=2", Host="127.0.0.1:8092"))
    assert r is not None and r.status_code == 303
    assert r.headers["Location"] == "/?x=1&y=2"
    cookie = r.headers["Set-Cookie"]
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie and "t0ken" not in cookie
    value = cookie.split(";")[0].split("=", 1)[1]
    ok = p.check(_req("/", Host="127.0.0.1:8092", Cookie=f'a="b; hmd_token_8092={value}'))
    assert ok is None
    assert p.check(_req("/", Host="127.0.0.1:8092")).status_code == 401
    assert p.check(_req("/?token=nope", Host="127.0.0.1:8092")).status_code == 401
    # an upgrade must come from the page's origin, token or not
    up = dict(Host="127.0.0.1:8092", Upgrade="websocket", Cookie=f"hmd_token_8092={value}")
    assert p.check(_req("/", **up)).status_code == 403
    assert p.check(_req("/", **up, Origin="http://127.0.0.1:8092")) is None
    assert p.check(_req("/", **up, Origin="null")).status_code == 403


def test_a_taken_port_is_refused_and_nothing_is_left_listening() -> None:
    first = serve_viser("127.0.0.1", 0)
    try:
        with pytest.raises(InputError, match=f"port {first.port} on 127.0.0.1 is not available"):
            serve_viser("127.0.0.1", first.port)
        conn = http.client.HTTPConnection("127.0.0.1", first.port, timeout=10)
        conn.request("GET", "/", headers={"Host": f"127.0.0.1:{first.port}"})
        assert conn.getresponse().status == 200
        conn.close()
    finally:
        first.stop()


def test_the_swap_of_viser_s_websockets_is_undone() -> None:
    import viser.infra._infra as infra
    import websockets

    served = serve_viser("127.0.0.1", 0)
    try:
        assert infra.websockets is websockets
    finally:
        served.stop()
