"""``/docs`` works without internet (issue 17): the Swagger UI page references only this server, and the assets
it names are served from the pinned ``swagger-ui-bundle-v2`` package. The recipe is FastAPI's "Custom Docs UI
Static Assets (Self-Hosting)" (fastapi.tiangolo.com/how-to/custom-docs-ui-assets); the outside reference for
"is it Swagger UI" is the bundle's own global, ``SwaggerUIBundle``, which the page's inline script calls."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from api.server import create_app
from api.settings import Settings


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> TestClient:
    # no lifespan (no ``with``): the docs need neither the engine nor the database; a token is set to show
    # that the docs and their assets are open like /healthz
    app = create_app(Settings(data_dir=tmp_path_factory.mktemp("docs"), workers=1, token="t0ken-for-docs"))
    return TestClient(app)


def _referenced_urls(html: str) -> list[str]:
    attrs = re.findall(r'(?:src|href)\s*=\s*["\']([^"\']+)["\']', html)
    js = re.findall(r'\burl\s*:\s*["\']([^"\']+)["\']', html)  # SwaggerUIBundle({url: '/openapi.json', ...})
    redirect = re.findall(r'oauth2RedirectUrl\s*:\s*[^"\']*["\']([^"\']+)["\']', html)
    return attrs + js + redirect


def test_docs_page_references_only_local_urls(client: TestClient) -> None:
    r = client.get("/docs")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    urls = _referenced_urls(r.text)
    assert any(u.endswith("swagger-ui-bundle.js") for u in urls), urls
    assert any(u.endswith("swagger-ui.css") for u in urls), urls
    assert "/openapi.json" in urls, urls
    remote = [u for u in urls if re.match(r"^(?:[a-z][a-z0-9+.-]*:)?//", u, re.I)]
    assert remote == [], f"/docs loads from outside the server: {remote}"
    assert "cdn" not in r.text.lower()
    assert "SwaggerUIBundle(" in r.text


def test_docs_assets_are_served_from_the_package(client: TestClient) -> None:
    from swagger_ui_bundle import swagger_ui_path

    html = client.get("/docs").text
    for url in _referenced_urls(html):
        if url.startswith("/openapi.json"):
            continue
        r = client.get(url)
        assert r.status_code == 200, (url, r.status_code)
        if url.endswith(".js"):
            assert "javascript" in r.headers["content-type"]
            # the package's file byte for byte, and it defines the global the page calls
            assert r.content == (Path(str(swagger_ui_path)) / "swagger-ui-bundle.js").read_bytes()
            assert b"SwaggerUIBundle" in r.content and len(r.content) > 100_000
        if url.endswith(".css"):
            assert r.headers["content-type"].startswith("text/css") and b".swagger-ui" in r.content


def test_docs_assets_serve_nothing_else(client: TestClient) -> None:
    assert client.get("/docs/assets/index.html").status_code == 404  # the package's demo page (a remote petstore)
    assert client.get("/docs/assets/..%2Fswagger-ui.css").status_code == 404
    assert client.get("/redoc").status_code == 404  # ReDoc would load from a CDN: not offered
    assert client.get("/docs/oauth2-redirect").status_code == 200


def test_docs_and_openapi_are_not_in_the_schema(client: TestClient) -> None:
    paths = client.get("/openapi.json").json()["paths"]
    assert not [p for p in paths if p.startswith("/docs")]
