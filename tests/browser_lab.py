"""JupyterLab + headless Chromium, driven by Playwright: shared by the browser test and benchmark.

Course machinery, not a part of the notes. :class:`Lab` starts a throw-away
JupyterLab server on a temporary copy of some notebooks (outputs cleared,
kernel ``python3``, every setting and cache in the temporary directory) and
stops it and its kernels again; :func:`open_and_run` loads a notebook in a
page and runs all its cells; :data:`INSTALL_PROBES` and the ``press``/``drag``
helpers time a slider move from the input event to the new picture in the
page (an ``<img>`` decoded after a MutationObserver saw it arrive, or an
ipympl canvas drawn), per explorer cell.

Only the standard library is imported at module level, so that collecting
this file (``--doctest-modules``) needs neither Playwright nor a browser.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--disable-sync",
    "--disable-quic",
    "--disable-dev-shm-usage",
]
VIEWPORT = {"width": 1280, "height": 1400}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def clean_notebook(nb: dict) -> dict:
    """A copy without outputs (no stale widget views) whose kernel is ``python3``."""
    nb = json.loads(json.dumps(nb))
    for cell in nb["cells"]:
        if cell["cell_type"] == "code":
            cell["outputs"], cell["execution_count"] = [], None
    nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb["metadata"].pop("widgets", None)
    return nb


def code_notebook(sources: list[str]) -> dict:
    """A notebook of code cells with the given sources (nbformat 4)."""
    cells = [
        {"cell_type": "code", "metadata": {}, "source": s, "outputs": [], "execution_count": None} for s in sources
    ]
    return {"nbformat": 4, "nbformat_minor": 5, "metadata": {}, "cells": cells}


class Lab:
    """A JupyterLab server on a temporary directory; a context manager.

    Parameters
    ----------
    tmp : Path
        An empty directory for the notebooks, settings, caches and logs.
    notebooks : dict
        File name -> notebook (a dict); written through :func:`clean_notebook`.
    pythonpath : str, optional
        Put first on the kernel's ``sys.path`` (to time another copy of camcourse).
    """

    def __init__(self, tmp: Path, notebooks: dict, pythonpath: str | None = None):
        self.tmp = Path(tmp)
        self.root = self.tmp / "root"
        self.root.mkdir(parents=True)
        for name, nb in notebooks.items():
            (self.root / name).write_text(json.dumps(clean_notebook(nb)))
        settings = self.tmp / "settings"
        for plugin, value in {
            "@jupyterlab/apputils-extension/notification.jupyterlab-settings": {
                "fetchNews": "false",
                "checkForUpdates": False,
            },
            "@jupyterlab/notebook-extension/tracker.jupyterlab-settings": {"windowingMode": "none"},
        }.items():
            path = settings / plugin
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(value))
        env = dict(os.environ)
        for var, sub in [
            ("JUPYTER_CONFIG_DIR", "config"),
            ("JUPYTER_RUNTIME_DIR", "runtime"),
            ("JUPYTERLAB_SETTINGS_DIR", "settings"),
            ("JUPYTERLAB_WORKSPACES_DIR", "workspaces"),
            ("IPYTHONDIR", "ipython"),
            ("MPLCONFIGDIR", "mpl"),
            ("XDG_CONFIG_HOME", "xdg-config"),
            ("XDG_CACHE_HOME", "xdg-cache"),
            ("JUPYTER_DATA_DIR", "data"),
        ]:
            (self.tmp / sub).mkdir(exist_ok=True)
            env[var] = str(self.tmp / sub)
        env.pop("MPLBACKEND", None)  # each notebook picks its own backend
        if pythonpath:
            env["PYTHONPATH"] = pythonpath + os.pathsep + env.get("PYTHONPATH", "")
        self.env = env
        self.server = None
        self.base = self.token = None

    def __enter__(self):
        port, self.token = _free_port(), secrets.token_hex(16)
        (self.tmp / "notary").mkdir(exist_ok=True)
        cmd = [
            sys.executable,
            "-m",
            "jupyterlab",
            "--no-browser",
            "--ip=127.0.0.1",
            f"--port={port}",
            "--port-retries=0",
            f"--IdentityProvider.token={self.token}",
            f"--ServerApp.root_dir={self.root}",
            "--LabApp.expose_app_in_browser=True",
            "--LabApp.news_url=None",
            "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate",
            "--ServerApp.terminals_enabled=False",
            f"--NotebookNotary.data_dir={self.tmp / 'notary'}",
            "--allow-root",
        ]
        self._log = open(self.tmp / "server.log", "w")
        self.server = subprocess.Popen(
            cmd, env=self.env, stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True
        )
        self.base = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 60
        while True:
            try:
                with urllib.request.urlopen(f"{self.base}/api/status?token={self.token}", timeout=2) as r:
                    if r.status == 200:
                        return self
            except OSError:
                pass
            if time.monotonic() > deadline or self.server.poll() is not None:
                self.__exit__(None, None, None)
                raise RuntimeError("JupyterLab did not start:\n" + self.log()[-3000:])
            time.sleep(0.3)

    def log(self) -> str:
        return (self.tmp / "server.log").read_text()

    def url(self, name: str, app: str = "lab/tree") -> str:
        return f"{self.base}/{app}/{name}?token={self.token}"

    def launch(self, playwright):
        """Headless Chromium with its profile and caches in the temporary directory."""
        return playwright.chromium.launch(
            executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS, env={**self.env, "HOME": str(self.tmp)}
        )

    def __exit__(self, *exc):
        if self.server is None:
            return
        kernels = _child_pids(self.server.pid)
        try:
            os.killpg(self.server.pid, signal.SIGTERM)
            self.server.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.killpg(self.server.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        for pid in kernels:  # kernels live in process groups of their own
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self._log.close()
        self.server = None


def _child_pids(parent: int) -> list[int]:
    pids = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                # Fields after the command name, which is in parentheses and may hold spaces.
                stat = (proc / "stat").read_text().rsplit(")", 1)[1].split()
                if int(stat[1]) == parent:
                    pids.append(int(proc.name))
            except (OSError, IndexError, ValueError):
                continue
    return pids


WAIT_READY = """async ([name, ms]) => {
  const t0 = Date.now();
  const sleep = (d) => new Promise(r => setTimeout(r, d));
  while (!(window.jupyterapp && window.jupyterapp.started)) { if (Date.now() - t0 > ms) return 'no app'; await sleep(200); }
  const app = window.jupyterapp;
  await Promise.race([app.restored, sleep(ms)]);
  let panel = null;
  while (!panel) {
    for (const w of app.shell.widgets('main')) { if (w.context && w.context.path.endsWith(name)) panel = w; }
    if (Date.now() - t0 > ms) return 'no panel'; if (!panel) await sleep(200);
  }
  await Promise.race([panel.context.ready, sleep(ms)]);
  await Promise.race([panel.sessionContext.ready, sleep(ms)]);
  while (!(panel.sessionContext.session && panel.sessionContext.session.kernel
           && panel.sessionContext.session.kernel.status === 'idle')) {
    if (Date.now() - t0 > ms) return 'kernel not idle'; await sleep(200);
  }
  window.__errors = [];
  panel.sessionContext.session.kernel.iopubMessage.connect((_, msg) => {
    if (msg.header.msg_type === 'error') window.__errors.push(msg.content.ename + ': ' + msg.content.evalue);
  });
  window.__panel = panel;
  return 'ok';
}"""

RUN_ALL = """async (ms) => {
  const t0 = Date.now();
  const sleep = (d) => new Promise(r => setTimeout(r, d));
  const panel = window.__panel;
  window.jupyterapp.commands.execute('notebook:run-all-cells');
  await sleep(500);
  while (true) {
    const kernel = panel.sessionContext.session.kernel;
    const cells = panel.content.widgets.filter(c => c.model.type === 'code');
    const pending = cells.filter(c => c.model.executionCount === null && c.model.sharedModel.getSource().trim());
    if (kernel.status === 'idle' && (pending.length === 0 || window.__errors.length)) return pending.length;
    if (Date.now() - t0 > ms) return -1;
    await sleep(300);
  }
}"""

COUNT_WIDGETS = """() => {
  const panel = window.__panel;
  let expected = 0;
  for (const c of panel.content.widgets) {
    if (c.model.type !== 'code') continue;
    const outs = c.model.outputs;
    for (let i = 0; i < outs.length; i++) {
      if (outs.get(i).data['application/vnd.jupyter.widget-view+json']) expected++;
    }
  }
  const rendered = document.querySelectorAll(
    '.jp-Cell-outputArea > .jp-OutputArea-child > .jp-OutputArea-output > .jupyter-widgets').length;
  return [expected, rendered];
}"""

# Timestamps (performance.now(), ms) of the user's input and of every new picture
# in each cell's output area: an <img> that arrived (MutationObserver) and has
# been decoded, up to the next animation frame (the one that paints it), or a
# canvas that was drawn into (drawImage: the explorers' page-drawn view, which
# starts every frame by drawing its background, or ipympl's), up to the next frame too. A picture replaced before it decoded never
# reached the screen and is not counted.
INSTALL_PROBES = """() => {
  const L = window.__lat = {keys: [], moves: [], pics: []};
  // Every new picture tells the waiters of WAIT_QUIET.
  L.waiters = new Set();
  L.pics.push = function (...items) {
    const n = Array.prototype.push.apply(this, items);
    for (const f of [...L.waiters]) f();
    return n;
  };
  document.addEventListener('keydown', () => L.keys.push(performance.now()), true);
  document.addEventListener('pointermove', (e) => { if (e.buttons) L.moves.push(performance.now()); }, true);
  document.addEventListener('pointerup', () => L.moves.push(performance.now()), true);
  const areas = [...document.querySelectorAll('.jp-Cell')].map(c => c.querySelector('.jp-Cell-outputArea'));
  const cellOf = (node) => areas.findIndex(a => a && a.contains(node));
  // Every comm message the page sends and every iopub message it receives,
  // when it crossed the kernel connection (page clock) and, for the kernel's,
  // the header date the kernel stamped it with (wall clock, same machine).
  L.msgs = [];
  const panel = window.__panel;
  if (panel) panel.sessionContext.session.kernel.anyMessage.connect((_, a) => {
    const m = a.msg, c = m.content || {}, d = c.data || {};
    if (a.direction === 'send' && m.header.msg_type !== 'comm_msg') return;
    if (a.direction === 'recv' && m.channel !== 'iopub') return;
    L.msgs.push({dir: a.direction, t: performance.now(), type: m.header.msg_type, id: m.header.msg_id,
                 parent: m.parent_header && m.parent_header.msg_id, date: m.header.date,
                 state: c.execution_state, method: d.method, nbuf: (m.buffers || []).length,
                 bytes: (m.buffers || []).reduce((s, b) => s + (b.byteLength || 0), 0)});
  });
  const seen = (img, tm) => {
    const src = img.src;
    img.decode().then(() => requestAnimationFrame(() => {
      if (img.isConnected && img.src === src) L.pics.push({cell: cellOf(img), t: performance.now(), tm, src});
    })).catch(() => {});
  };
  // A text picture (the transport-floor Label of bench_browser): painted at the next frame.
  const textBox = (node) => {
    const el = node.nodeType === 1 ? node : node.parentElement;
    return el && el.closest('.camcourse-probe-text');
  };
  const obs = new MutationObserver((records) => {
    const tm = performance.now();
    const boxes = new Set(records.filter(r => r.type !== 'attributes').map(r => textBox(r.target)).filter(b => b));
    for (const box of boxes) {
      requestAnimationFrame(() => L.pics.push({cell: cellOf(box), t: performance.now(), tm, src: box.textContent}));
    }
    for (const r of records) {
      if (r.type === 'attributes' && r.target.tagName === 'IMG') seen(r.target, tm);
      for (const n of r.addedNodes || []) {
        if (n.nodeType !== 1) continue;
        if (n.tagName === 'IMG') seen(n, tm);
        else n.querySelectorAll('img').forEach(i => seen(i, tm));
      }
    }
  });
  for (const a of areas) if (a) obs.observe(a, {childList: true, subtree: true, attributes: true,
                                                  characterData: true, attributeFilter: ['src']});
  const draw = CanvasRenderingContext2D.prototype.drawImage;
  CanvasRenderingContext2D.prototype.drawImage = function (...args) {
    const r = draw.apply(this, args);
    const cell = cellOf(this.canvas);
    // Drawn into the canvas now, on the screen with the next frame (as an <img> above).
    if (cell >= 0) {
      const tm = performance.now();
      requestAnimationFrame(() => L.pics.push({cell, t: performance.now(), tm, src: null}));
    }
    return r;
  };
  return areas.length;
}"""


def open_and_run(page, lab: Lab, name: str, timeout_s: float = 240):
    """Load ``name`` in JupyterLab, run all cells; return the kernel errors seen (a list)."""
    page.goto(lab.url(name), timeout=60000)
    status = page.evaluate(WAIT_READY, [name, 90000])
    if status != "ok":
        raise RuntimeError(f"JupyterLab did not get ready: {status}")
    pending = page.evaluate(RUN_ALL, int(timeout_s * 1000))
    errors = page.evaluate("() => window.__errors")
    if pending != 0 and not errors:
        raise RuntimeError("not every cell ran (timeout)")
    return errors


def cell_area(page, cell: int):
    return page.locator(".jp-Cell").nth(cell).locator(".jp-Cell-outputArea")


def _pics(page, cell: int) -> list[dict]:
    return page.evaluate("(c) => window.__lat.pics.filter(p => p.cell === c)", cell)


# Waits inside the page for the pictures of a cell: a callback on every new
# picture and one timer, instead of asking the page from Python every 20 ms.
# That polling was itself a load on the page's main thread (a CDP evaluate
# per poll, about 19 per press) and ran right through the press it timed.
WAIT_QUIET = """([cell, count, quietMs, timeoutMs]) => new Promise((resolve) => {
  const L = window.__lat;
  const mine = () => L.pics.filter(p => p.cell === cell);
  let timer = null, last = -1;
  const finish = () => { L.waiters.delete(check); clearTimeout(timer); clearTimeout(limit); resolve(mine()); };
  const check = () => {
    const n = mine().length;
    if (n > count && n !== last) { last = n; clearTimeout(timer); timer = setTimeout(finish, quietMs); }
  };
  const limit = setTimeout(finish, timeoutMs);
  L.waiters.add(check);
  check();
})"""


def wait_quiet(page, cell: int, count: int, quiet_s: float = 0.3, timeout_s: float = 10.0) -> list[dict]:
    """Wait for more than ``count`` pictures in ``cell`` and then ``quiet_s`` without another."""
    return page.evaluate(WAIT_QUIET, [cell, count, quiet_s * 1000, timeout_s * 1000])


def press(page, cell: int, key: str) -> float | None:
    """Press ``key`` on the focused slider of ``cell``: ms from keydown to the first new picture."""
    n0 = len(_pics(page, cell))
    page.keyboard.press(key)
    pics = wait_quiet(page, cell, n0)
    if len(pics) <= n0:
        return None
    t_key = page.evaluate("() => window.__lat.keys[window.__lat.keys.length - 1]")
    return pics[n0]["t"] - t_key


# The stages of the last key press in a cell, on the page's clock (ms): the
# keydown, the slider's comm message sent, the kernel's busy status, its
# first message with binary buffers (the picture) and its idle status, each
# stamped by the kernel (``*_k``, its wall clock moved to the page's) and
# received by the page (``*_r``); the picture's DOM mutation and its paint.
STAGES = """([cell, tkey]) => {
  const L = window.__lat, origin = performance.timeOrigin;
  const kt = (d) => (d ? Date.parse(d) - origin : null);
  const sends = L.msgs.filter(m => m.dir === 'send' && m.t >= tkey && m.type === 'comm_msg');
  if (!sends.length) return null;
  const s = sends[0];
  const mine = L.msgs.filter(m => m.dir === 'recv' && m.parent === s.id);
  const busy = mine.find(m => m.type === 'status' && m.state === 'busy');
  const idle = mine.find(m => m.type === 'status' && m.state === 'idle');
  const pic = mine.find(m => m.type === 'comm_msg' && m.nbuf > 0) ||
              mine.find(m => m.type === 'comm_msg' && m.method === 'update');
  const echo = mine.filter(m => m.method === 'echo_update').length;
  const p = L.pics.filter(q => q.cell === cell && q.t >= tkey)[0];
  if (!busy || !idle || !pic || !p) return null;
  return {key: tkey, send: s.t, busy_k: kt(busy.date), busy_r: busy.t, pic_k: kt(pic.date), pic_r: pic.t,
          idle_k: kt(idle.date), idle_r: idle.t, dom: p.tm, paint: p.t, sends: sends.length,
          replies: mine.length, echoes: echo, bytes: pic.bytes};
}"""


def press_stages(page, cell: int, key: str) -> dict | None:
    """Press ``key`` as :func:`press` does; the :data:`STAGES` of that press as intervals (ms), or None.

    ``key_to_send``: keydown to the comm message leaving the page;
    ``to_kernel``: to the kernel starting on it (busy); ``kernel``: to the
    picture message stamped; ``to_page``: to the page receiving it;
    ``to_dom``: to the picture in the DOM; ``to_paint``: to the frame that
    paints it (decoded); ``total`` = keydown to paint; ``idle_after``: the
    kernel's idle status after the picture message (the slider's next
    message waits for it).
    """
    n0 = len(_pics(page, cell))
    page.keyboard.press(key)
    pics = wait_quiet(page, cell, n0)
    if len(pics) <= n0:
        return None
    t_key = page.evaluate("() => window.__lat.keys[window.__lat.keys.length - 1]")
    st = page.evaluate(STAGES, [cell, t_key])
    if st is None:  # the picture came, but its messages were not all seen
        return {"total": pics[n0]["t"] - t_key}
    return {
        "total": st["paint"] - st["key"],
        "key_to_send": st["send"] - st["key"],
        "to_kernel": st["busy_k"] - st["send"],
        "kernel": st["pic_k"] - st["busy_k"],
        "to_page": st["pic_r"] - st["pic_k"],
        "to_dom": st["dom"] - st["pic_r"],
        "to_paint": st["paint"] - st["dom"],
        "idle_after": st["idle_k"] - st["pic_k"],
        "sends": st["sends"],
        "echoes": st["echoes"],
        "bytes": st["bytes"],
    }


def slider_handle(page, cell: int, index: int = 0):
    return cell_area(page, cell).locator(".widget-slider .noUi-handle").nth(index)


def drag(page, cell: int, dx: float, steps: int = 20, interval_s: float = 0.016, index: int = 0) -> dict:
    """Drag a slider's handle by ``dx`` pixels in ``steps`` moves, one every ``interval_s``.

    Returns the number of input events and of pictures after the first event,
    and ms from the last input event (the release) to the last picture.
    """
    handle = slider_handle(page, cell, index)
    handle.scroll_into_view_if_needed()
    box = handle.bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    n0 = len(_pics(page, cell))
    m0 = page.evaluate("() => window.__lat.moves.length")
    page.mouse.move(x, y)
    page.mouse.down()
    for k in range(1, steps + 1):
        page.mouse.move(x + dx * k / steps, y)
        time.sleep(interval_s)
    page.mouse.up()
    pics = wait_quiet(page, cell, n0, quiet_s=1.5, timeout_s=15)
    moves = page.evaluate("(m0) => window.__lat.moves.slice(m0)", m0)
    new = pics[n0:]
    if not new or not moves:
        return {"events": len(moves), "pictures": len(new), "last_ms": None}
    return {
        "events": len(moves),
        "pictures": len([p for p in new if p["t"] >= moves[0]]),
        "after_release": len([p for p in new if p["tm"] >= moves[-1]]),
        "last_ms": new[-1]["t"] - moves[-1],
    }


KERNEL_RUN = """async (code) => {
  const kernel = window.__panel.sessionContext.session.kernel;
  const future = kernel.requestExecute({code, silent: false, store_history: false});
  let out = '';
  future.onIOPub = (msg) => {
    if (msg.header.msg_type === 'stream') out += msg.content.text;
    if (msg.header.msg_type === 'error') out += 'ERROR ' + msg.content.ename + ': ' + msg.content.evalue;
  };
  await Promise.race([future.done, new Promise(r => setTimeout(r, 120000))]);
  return out;
}"""

# The picture a cell shows now, base64 PNG: the page-drawn canvas or the ipympl canvas, else the <img>.
PICTURE = """async (cell) => {
  const area = document.querySelectorAll('.jp-Cell')[cell].querySelector('.jp-Cell-outputArea');
  const canvas = area.querySelector('.camcourse-live-canvas') || area.querySelector('.jupyter-matplotlib-canvas-div canvas');
  if (canvas) return canvas.toDataURL('image/png').split(',')[1];
  const img = area.querySelector('img');
  if (!img) return null;
  const blob = await (await fetch(img.src)).blob();
  return await new Promise(r => { const f = new FileReader(); f.onload = () => r(f.result.split(',')[1]);
                                  f.readAsDataURL(blob); });
}"""


def kernel_run(page, code: str) -> str:
    """Run ``code`` in the notebook's kernel; its printed text."""
    return page.evaluate(KERNEL_RUN, code)


def off_fraction(shown, ref, levels: int = 24) -> float:
    """Fraction of pixels where two (H, W, 3) pictures differ, after a 3 x 3 mean: more than ``levels`` in a channel.

    The explorers' live view is drawn by the browser's canvas, whose
    antialiasing and glyph outlines differ from Agg's at edge pixels (up to
    about a pixel); averaged over 3 x 3 pixels the two agree within 24 levels
    but at about 0.1% of the pixels (tests/test_browser.py), while a wrong,
    missing or displaced artist differs over far more.
    """
    import numpy as np

    def mean3(a):
        a = np.pad(np.asarray(a, dtype=float), ((1, 1), (1, 1), (0, 0)), mode="edge")
        h, w = a.shape[0] - 2, a.shape[1] - 2
        return sum(a[dy : dy + h, dx : dx + w] for dy in range(3) for dx in range(3)) / 9.0

    return float((np.abs(mean3(shown) - mean3(ref)).max(axis=-1) > levels).mean())


def picture(page, cell: int) -> bytes | None:
    import base64

    data = page.evaluate(PICTURE, cell)
    return base64.b64decode(data) if data else None


def first_picture(page, cell: int, seconds: float = 10) -> bytes | None:
    """The cell's picture once one is drawn (PNG bytes), or None after ``seconds``.

    The page-drawn view decodes its background before its first drawing, so
    just after a view opens (the slideshow's) its canvas may still be the
    blank, transparent 300 x 150 of a new canvas; every explorer picture is opaque.
    """
    import io
    import time

    import numpy as np
    from PIL import Image

    deadline = time.monotonic() + seconds
    while True:
        png = picture(page, cell)
        if png is not None and np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"))[..., 3].any():
            return png
        if time.monotonic() > deadline:
            return None
        time.sleep(0.1)
