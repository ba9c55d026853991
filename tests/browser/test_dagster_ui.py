"""The Dagster UI in headless Chromium: both asset graphs, a survey launched, its stereonet shown.

The webserver runs alone on a free loopback port with its own DAGSTER_HOME (SQLite, the default
run coordinator: runs start at once, no daemon needed), survey root and warehouse in a tmp dir,
and is always stopped in teardown. Chromium (Debian's, installed by scripts/setup.sh) is driven
over the DevTools protocol with the `websockets` client the webserver already depends on, so
the test needs no browser download and no extra package. Screenshots go to
`test-artifacts/browser/`.
"""

from __future__ import annotations

import base64
import itertools
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

REPO = Path(__file__).resolve().parents[2]
ARTIFACTS = REPO / "test-artifacts" / "browser"
SURVEY = "ui__2026-01-05"
LOCATION = "aras"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _chromium() -> str:
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    pytest.skip("Debian's chromium is not installed and scripts/setup.sh could not install it")


class Page:
    """The few DevTools calls the test needs: navigate, evaluate, click by text, screenshot."""

    def __init__(self, ws_url: str) -> None:
        from websockets.sync.client import connect

        self.ws = connect(ws_url, max_size=None, open_timeout=30)
        self.ids = itertools.count(1)
        self.call("Page.enable")
        self.call("Runtime.enable")

    def call(self, method: str, timeout_s: float = 60.0, **params) -> dict:
        msg_id = next(self.ids)
        self.ws.send(json.dumps({"id": msg_id, "method": method, "params": params}))
        deadline = time.monotonic() + timeout_s
        while True:
            reply = json.loads(self.ws.recv(timeout=max(0.1, deadline - time.monotonic())))
            if reply.get("id") == msg_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})

    def evaluate(self, expression: str):  # noqa: ANN201 - whatever the page returns
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True,
                           awaitPromise=True)
        if "exceptionDetails" in result:
            raise RuntimeError(f"page script failed: {result['exceptionDetails']}")
        return result["result"].get("value")

    def goto(self, url: str) -> None:
        self.call("Page.navigate", url=url)

    def wait_for(self, expression: str, what: str, timeout_s: float = 90.0, shot: str = "",
                 fail_if: str = ""):  # noqa: ANN201 - the expression's value
        """Poll `expression` until truthy; stop early (and fail) when `fail_if` becomes truthy."""
        deadline = time.monotonic() + timeout_s
        failed = False
        while time.monotonic() < deadline and not failed:
            try:
                value = self.evaluate(expression)
                failed = bool(fail_if) and bool(self.evaluate(fail_if))
            except RuntimeError:
                value = None
            if value:
                return value
            time.sleep(0.5)
        self.screenshot(shot or "timeout")
        text = self.evaluate("document.body ? document.body.innerText.slice(0, 3000) : ''")
        why = "it failed" if failed else f"timed out after {timeout_s:.0f} s"
        raise AssertionError(f"{why} waiting for {what}; page text:\n{text}")

    def text_present(self, *words: str) -> str:
        checks = " && ".join(f"document.body.innerText.includes({json.dumps(w)})" for w in words)
        return f"!!document.body && {checks}"

    def click_text(self, pattern: str, what: str, timeout_s: float = 60.0) -> None:
        """Click the first visible button or link whose text matches the regex `pattern`."""
        js = f"""(() => {{
            const re = new RegExp({json.dumps(pattern)});
            const els = [...document.querySelectorAll('button, a, [role=button], [role=menuitem]')]
              .filter(e => e.offsetParent !== null && re.test(e.innerText.trim())
                      && !e.disabled && e.getAttribute('aria-disabled') !== 'true');
            if (!els.length) return false;
            els[0].click();
            return true;
        }})()"""
        self.wait_for(js, what, timeout_s)

    def screenshot(self, name: str) -> Path:
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        data = self.call("Page.captureScreenshot", format="png")["data"]
        path = ARTIFACTS / f"{name}.png"
        path.write_bytes(base64.b64decode(data))
        return path

    def close(self) -> None:
        self.ws.close()


def _run_failures(home: Path) -> str:
    """The step failures recorded in the webserver's instance, for a readable test failure."""
    from dagster import DagsterEventType, DagsterInstance

    with DagsterInstance.from_config(str(home)) as instance:
        lines = []
        for run in instance.get_runs(limit=5):
            for entry in instance.all_logs(run.run_id, of_type=DagsterEventType.STEP_FAILURE):
                error = entry.dagster_event.event_specific_data.error
                lines.append(f"{entry.step_key}: {error.message.strip() if error else ''}")
        return "\n".join(lines)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


@pytest.fixture()
def webserver(tmp_path, small_scene_dir):
    """A webserver on a free loopback port, its own instance, one registered survey."""
    home, root, wh = tmp_path / "home", tmp_path / "surveys", tmp_path / "warehouse"
    home.mkdir()
    (root / SURVEY).mkdir(parents=True)
    shutil.copy(small_scene_dir / "cloud.laz", root / SURVEY / "cloud.laz")
    (home / "dagster.yaml").write_text(
        "telemetry:\n  enabled: false\n"
        f"storage:\n  sqlite:\n    base_dir: {home / 'storage'}\n"
        "run_coordinator:\n  module: dagster._core.run_coordinator\n  class: DefaultRunCoordinator\n")
    (home / "workspace.yaml").write_text(
        "load_from:\n  - python_module:\n      module_name: pipelines.definitions\n"
        f"      location_name: {LOCATION}\n      working_directory: {REPO}\n")
    env = {**os.environ, "DAGSTER_HOME": str(home), "ARAS_SURVEY_ROOT": str(root),
           "ARAS_WAREHOUSE": str(wh), "PYTHONPATH": str(REPO)}
    subprocess.run([sys.executable, "-c", "from dagster import DagsterInstance; "
                    "DagsterInstance.get().add_dynamic_partitions('survey', ['" + SURVEY + "'])"],
                   env=env, check=True, cwd=REPO, timeout=120)
    port = _free_port()
    webserver_bin = Path(sys.executable).with_name("dagster-webserver")
    log = (tmp_path / "webserver.log").open("w")
    proc = subprocess.Popen([str(webserver_bin), "-h", "127.0.0.1", "-p", str(port), "-w",
                             str(home / "workspace.yaml")], cwd=REPO, env=env, stdout=log,
                            stderr=subprocess.STDOUT, start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 180
        while True:
            if proc.poll() is not None:
                raise AssertionError("webserver exited:\n" + (tmp_path / "webserver.log").read_text())
            try:
                if httpx.get(f"{url}/server_info", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                raise AssertionError("webserver did not answer in 180 s")
            time.sleep(0.5)
        yield {"url": url, "home": home, "warehouse": wh, "log": tmp_path / "webserver.log"}
    finally:
        _stop(proc)
        log.close()


@pytest.fixture()
def page(tmp_path):
    binary = _chromium()
    profile = tmp_path / "chromium-profile"
    proc = subprocess.Popen(
        [binary, "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
         "--disable-background-networking", "--disable-component-update", "--no-first-run",
         "--no-default-browser-check", f"--user-data-dir={profile}", "--remote-debugging-port=0",
         "--remote-allow-origins=*", "--window-size=1600,1000", "about:blank"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 60
        while not (port_file.exists() and port_file.read_text().strip()):
            if proc.poll() is not None or time.monotonic() > deadline:
                raise AssertionError("chromium did not start its DevTools endpoint")
            time.sleep(0.2)
        port = int(port_file.read_text().split()[0])
        targets = httpx.get(f"http://127.0.0.1:{port}/json/list", timeout=10).json()
        ws = next(t["webSocketDebuggerUrl"] for t in targets if t["type"] == "page")
        p = Page(ws)
        yield p
        p.close()
    finally:
        _stop(proc)


def test_ui_shows_graphs_launches_a_survey_and_shows_its_stereonet(webserver, page):
    base = f"{webserver['url']}/locations/{LOCATION}"
    page.goto(f"{base}/asset-groups/survey")
    page.wait_for(page.text_present("survey_cloud", "joint_sets", "survey_files"),
                  "the survey asset graph", timeout_s=120, shot="01-survey-graph")
    if page.evaluate("document.body.innerText.includes('Join the Dagster community')"):
        page.click_text(r"^Skip$", "the Skip button of the first-visit dialog")
        page.wait_for("!document.body.innerText.includes('Join the Dagster community')",
                      "the first-visit dialog to close")
    page.screenshot("01-survey-graph")
    page.goto(f"{base}/asset-groups/mission")
    page.wait_for(page.text_present("mission_dem", "mission_tour"), "the mission asset graph",
                  shot="02-mission-graph")
    page.screenshot("02-mission-graph")

    page.goto(f"{base}/asset-groups/survey")
    page.wait_for(page.text_present("survey_cloud", "joint_sets"), "the survey graph again")
    page.click_text(r"^Materialize all", "the Materialize all button")
    page.wait_for(page.text_present("Partition selection"), "the partition dialog", shot="03-dialog")
    page.click_text(r"^All$", "the All partitions choice")
    page.wait_for(page.text_present("1 partition", SURVEY), "the survey partition selected",
                  shot="03-dialog")
    page.screenshot("03-launch-dialog")
    page.click_text(r"^Launch 1 run$", "the launch button")
    page.wait_for("!document.body.innerText.includes('Launch runs to materialize')",
                  "the launch to be accepted", shot="04-launch")

    page.goto(f"{webserver['url']}/runs")
    try:
        page.wait_for(page.text_present("Success"), "the run to succeed", timeout_s=300,
                      shot="04-runs", fail_if=page.text_present("Failure"))
    except AssertionError as exc:
        raise AssertionError(f"{exc}\nstep failures:\n{_run_failures(webserver['home'])}") from None
    page.screenshot("04-run-succeeded")

    page.goto(f"{webserver['url']}/assets/survey_files?partition={SURVEY}")
    page.wait_for(page.text_present("stereonet", "labelled_cloud"), "the asset's metadata",
                  shot="05-asset")
    page.click_text(r"^\[Show Markdown\]$", "the stereonet's Show Markdown link")
    page.wait_for("[...document.querySelectorAll('img')].some(i => i.src.startsWith("
                  "'data:image/png;base64,') && i.naturalWidth > 100)",
                  "the stereonet image in the asset's metadata", shot="05-asset")
    page.screenshot("05-stereonet-metadata")
    # the run the UI launched wrote the survey's partition of the warehouse
    import pandas as pd

    sets = pd.read_parquet(webserver["warehouse"] / "sets" / f"survey={SURVEY}" / "part-0.parquet")
    assert len(sets) >= 1 and {"set_id", "dip_deg", "dip_direction_deg"} <= set(sets.columns)

    page.goto(f"{webserver['url']}/assets/sets?view=checks")
    page.wait_for(page.text_present("sets_backed_by_joints", "schema_as_documented"),
                  "the checks of the sets asset", shot="06-checks")
    page.screenshot("06-sets-checks")
