"""The course's JupyterLab page config (``camcourse/data/camcourse-page-config.json``, issue 15).

JupyterLab's ``faviconbusy`` plugin swaps the tab's icon on every busy/idle
status of the kernel, and the kernel reports both for every comm message, so
each step of an explorer's slider made the page fetch and decode two icons on
its main thread, in the middle of the step's messages (about 10 ms per key
press in headless Chromium, ``benchmarks/bench_browser.py``). The course
disables that one plugin; the notebook toolbar's kernel indicator and the
status bar still show busy and idle, which the browser test below checks.
"""

from __future__ import annotations

import json
import sys
import tomllib
from pathlib import Path

import browser_lab
from playwright.sync_api import sync_playwright

REPO = Path(__file__).resolve().parents[1]
PAGE_CONFIG = REPO / "camcourse" / "data" / "camcourse-page-config.json"
CONFIG_DIR = "etc/jupyter/labconfig/page_config.d"
FAVICON = "@jupyterlab/application-extension:faviconbusy"


def test_page_config_disables_only_the_favicon_swap():
    assert json.loads(PAGE_CONFIG.read_text()) == {"disabledExtensions": {FAVICON: True}}


def test_plugin_id_is_one_jupyterlab_has():
    # A misspelt id would disable nothing, silently.
    static = Path(sys.prefix) / "share" / "jupyter" / "lab" / "static"
    assert any(f'id:"{FAVICON}"' in p.read_text(errors="replace") for p in static.glob("*.js"))


def test_wheel_and_venv_install_it_where_jupyterlab_reads_page_config():
    files = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["data-files"]
    assert files[CONFIG_DIR] == ["camcourse/data/camcourse-page-config.json"]
    from jupyterlab_server.config import get_static_page_config

    assert get_static_page_config().get("disabledExtensions", {}).get(FAVICON) is True


BUSY_STATE = """async (plugin) => {
  const app = window.jupyterapp, panel = window.__panel;
  const idleIcon = document.querySelector('link.idle.favicon');
  const seen = {indicator: false, iconSwapped: false};
  const look = () => {
    if (document.querySelector('.jp-Notebook-ExecutionIndicator[data-status="busy"]')) seen.indicator = true;
    if (idleIcon && idleIcon.rel !== 'icon') seen.iconSwapped = true;
  };
  const timer = setInterval(look, 20);
  await panel.sessionContext.session.kernel.requestExecute({code: 'import time; time.sleep(1.0)'}).done;
  await new Promise(r => setTimeout(r, 200));
  clearInterval(timer);
  return {plugin: app.hasPlugin(plugin), idleIcon: !!idleIcon, ...seen};
}"""


def test_kernel_busy_shows_in_the_toolbar_not_in_the_favicon(tmp_path, chromium):
    notebook = browser_lab.code_notebook(["1 + 1"])
    with browser_lab.Lab(tmp_path, {"n.ipynb": notebook}) as lab, sync_playwright() as pw:
        browser = lab.launch(pw)
        try:
            page = browser.new_page(viewport=browser_lab.VIEWPORT)
            assert browser_lab.open_and_run(page, lab, "n.ipynb") == []
            state = page.evaluate(BUSY_STATE, FAVICON)
        finally:
            browser.close()
    assert state == {"plugin": False, "idleIcon": True, "indicator": True, "iconSwapped": False}
