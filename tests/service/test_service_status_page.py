"""The operator's status page in headless Chromium: it renders and shows the received-capture count."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from ofs_mission.appsim.placeholder import thin_every, write_placeholder_captures

pytestmark = pytest.mark.network
CHROMIUM = shutil.which("chromium")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _chromium(tmp_path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={tmp_path / 'profile'}", *args],
                          capture_output=True, text=True, timeout=90)


@pytest.fixture
def assessed_survey(service, svc, tmp_path):
    """A survey with a thinned capture delivered and its coverage assessed (so gaps are drawn)."""
    survey = svc.create_survey(service)
    mission = svc.fetch_mission(service, survey["id"])
    manifest = write_placeholder_captures(mission, tmp_path / "caps", keep=thin_every(6))
    report = svc.app_sim(service, survey["id"], tmp_path / "caps")
    assert report["feedback"]["gap_count"] > 0
    return survey["id"], len(manifest.records), report["feedback"]["gap_count"]


def test_status_page_needs_the_token(service):
    with service.client(token="") as c:
        assert c.get("/").status_code == 401
        login = c.get("/", params={"token": service.token})
    assert login.status_code == 303 and "httponly" in login.headers["set-cookie"].lower()
    with service.client(token="") as c:
        c.cookies.set("ofs_token", service.token)
        page = c.get("/")
    assert page.status_code == 200 and "id='surveys'" in page.text


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (make system-deps installs it)")
def test_status_page_renders_in_headless_chromium(service, assessed_survey, tmp_path):
    sid, received, gaps = assessed_survey
    url = f"{service.url}/?token={service.token}&survey={sid}"
    run = _chromium(tmp_path, "--dump-dom", url)
    assert run.returncode == 0, run.stderr[-2000:]
    dom = run.stdout
    count = re.search(r"id=\"received-count\">(\d+)<", dom)
    assert count and int(count.group(1)) == received
    assert dom.count('class="capture"') == received
    assert dom.count('class="gap"') >= gaps
    assert dom.count('class="strip"') > 0 and 'class="area"' in dom
    shot = tmp_path / "status.png"
    run = _chromium(tmp_path, "--window-size=900,1200", f"--screenshot={shot}", url)
    assert run.returncode == 0 and shot.stat().st_size > 10_000
    from PIL import Image

    with Image.open(shot) as img:
        colours = img.convert("RGB").getcolors(maxcolors=1_000_000)
    assert colours is not None and len(colours) > 20  # drawn, not a blank page
