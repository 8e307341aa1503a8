#!/usr/bin/python3
"""The page of `tierflow view` in a real browser: Debian's chromium, headless, driven through the
DevTools protocol (python3-websocket). Loads the page, drags the mouse over the canvas, checks
that the canvas pixels changed and that the status line reports a frame time, and saves a
screenshot.

    browser_test.py TIERFLOW SCENE.json SCREENSHOT.png [--data DIR]

Exit 0 when the page works, 1 when it does not, 77 (ctest's skip code) when no browser or no
python3-websocket is installed (`tools/setup.sh test` installs both).
"""

import argparse
import base64
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request

SKIP = 77


def fail(message):
    print("browser_test: FAIL: " + message, file=sys.stderr)
    sys.exit(1)


def skip(message):
    print("browser_test: SKIPPED: " + message, file=sys.stderr)
    sys.exit(SKIP)


class DevTools:
    """One page target of the browser, spoken to over its WebSocket."""

    def __init__(self, websocket_url, websocket_module):
        self.socket = websocket_module.create_connection(websocket_url, timeout=120)
        self.next_id = 0

    def call(self, method, **params):
        self.next_id += 1
        self.socket.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:  # events arrive in between; the answer carries our id
            message = json.loads(self.socket.recv())
            if message.get("id") == self.next_id:
                if "error" in message:
                    fail(method + ": " + json.dumps(message["error"]))
                return message.get("result", {})

    def evaluate(self, expression):
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in result:
            fail("page script failed: " + json.dumps(result["exceptionDetails"])[:300])
        return result["result"].get("value")

    def wait_for(self, expression, what, seconds=120):
        deadline = time.time() + seconds
        while time.time() < deadline:
            value = self.evaluate(expression)
            if value:
                return value
            time.sleep(0.1)
        fail("timed out waiting for " + what + "; status line: " + repr(self.evaluate(STATUS)) +
             ", error line: " + repr(self.evaluate("document.getElementById('error')?.textContent")))


# Safe before the page has loaded (the navigation may still be under way).
STATUS = "(document.getElementById('status')?.textContent || '')"
FRAMES = "Number(document.getElementById('status')?.dataset.frames || 0)"
CANVAS_PIXELS = "document.getElementById('view').toDataURL('image/png')"


def read_line_with(stream, pattern, what, seconds=120):
    deadline = time.time() + seconds
    while time.time() < deadline:
        line = stream.readline()
        if not line:
            break
        match = re.search(pattern, line)
        if match:
            return match
    fail("no " + what + " printed")


def drain(stream):
    """Reads what a child keeps printing, so that a full pipe never blocks it."""
    threading.Thread(target=lambda: [None for _ in stream], daemon=True).start()


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("tierflow")
    parser.add_argument("scene")
    parser.add_argument("screenshot")
    parser.add_argument("--data", default=None)
    parser.add_argument("--budget", default=None,
                        help="serve with --budget MS: after the drag the page refines until the server says done")
    args = parser.parse_args()

    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        skip("no chromium installed (apt-get install chromium, or tools/setup.sh test)")
    try:
        import websocket
    except ImportError:
        skip("no python3-websocket installed (apt-get install python3-websocket, or tools/setup.sh test)")

    processes = []
    profile = tempfile.mkdtemp(prefix="tierflow-view-browser-")
    try:
        command = [args.tierflow, "view", args.scene, "--port", "0"]
        if args.data:
            command += ["--data", args.data]
        if args.budget:
            command += ["--budget", args.budget]
        server = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
        processes.append(server)
        url = read_line_with(server.stdout, r"(http://\S+)", "server URL").group(1)
        drain(server.stdout)

        # --no-sandbox: CI runs as root, where chromium's sandbox refuses to start.
        chrome = subprocess.Popen([browser, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                                   "--remote-debugging-port=0", "--user-data-dir=" + profile,
                                   "--window-size=900,700", "about:blank"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                  start_new_session=True)
        processes.append(chrome)
        devtools_port = read_line_with(chrome.stderr, r"DevTools listening on ws://[^:]+:(\d+)/",
                                       "DevTools address").group(1)
        drain(chrome.stderr)
        targets = json.load(urllib.request.urlopen("http://127.0.0.1:%s/json/list" % devtools_port, timeout=30))
        pages = [target for target in targets if target.get("type") == "page"]
        if not pages:
            fail("the browser has no page target")
        page = DevTools(pages[0]["webSocketDebuggerUrl"], websocket)
        page.call("Page.enable")
        page.call("Page.navigate", url=url)

        page.wait_for(FRAMES + " >= 1", "the first frame")
        before = page.evaluate(CANVAS_PIXELS)
        box = page.evaluate("(() => { const r = document.getElementById('view').getBoundingClientRect();"
                            " return [r.left, r.top, r.width, r.height]; })()")
        x, y = box[0] + box[2] / 2, box[1] + box[3] / 2
        frames = page.evaluate(FRAMES)
        page.call("Input.dispatchMouseEvent", type="mousePressed", x=x, y=y, button="left", buttons=1, clickCount=1)
        for step in range(1, 11):
            page.call("Input.dispatchMouseEvent", type="mouseMoved", x=x + 8 * step, y=y + 3 * step,
                      button="left", buttons=1)
            time.sleep(0.05)
        page.call("Input.dispatchMouseEvent", type="mouseReleased", x=x + 80, y=y + 30, button="left", buttons=0,
                  clickCount=1)
        # The still after the drag: a PNG frame once the mouse is up; with a budget, the last of
        # the refinement frames, the server having said that no more follow.
        last = "refining PNG (done)" if args.budget else "still PNG"
        page.wait_for("(%s) > %d && %s.includes('%s')" % (FRAMES, frames, STATUS, last), "a frame after the drag")
        if args.budget and "level: " not in page.evaluate(STATUS):
            fail("a budgeted frame's status line names no level: " + repr(page.evaluate(STATUS)))
        after = page.evaluate(CANVAS_PIXELS)
        status = page.evaluate(STATUS)
        if after == before:
            fail("the canvas did not change after dragging the mouse")
        if not re.search(r"frame \d+(\.\d+)? ms", status):
            fail("the status line reports no frame time: " + repr(status))
        error = page.evaluate("document.getElementById('error').textContent")
        if error:
            fail("the page reports an error: " + error)

        shot = page.call("Page.captureScreenshot", format="png")
        os.makedirs(os.path.dirname(os.path.abspath(args.screenshot)), exist_ok=True)
        with open(args.screenshot, "wb") as output:
            output.write(base64.b64decode(shot["data"]))
        print("browser_test: the canvas changed, status: " + status.replace("\n", " | "))
        print("browser_test: screenshot " + args.screenshot)
    finally:
        # The browser's own children (renderer, zygote) share its session: end them with it.
        for process in processes:
            if process.poll() is None:
                if process is not processes[0]:
                    os.killpg(process.pid, signal.SIGTERM)
                else:
                    process.terminate()
        for process in processes:
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
        shutil.rmtree(profile, ignore_errors=True)


if __name__ == "__main__":
    main()
