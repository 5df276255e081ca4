"""Driving the dashboard from headless Chromium (the browser tests and the latency benchmark),
or as a bare websocket tab (many tabs without browsers: the memory benchmark, cluster tests).

Debian's ``/usr/bin/chromium``; Playwright cannot download browsers on these machines.
"""

from __future__ import annotations

import threading
from typing import Any

CHROMIUM = "/usr/bin/chromium"
#: Launch flags measured to work here (no sandbox as root, software WebGL, no network chatter).
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def number_box(page: Any, label: str) -> Any:
    """The number box beside the viser slider labelled ``label`` (a Playwright locator)."""
    uid = page.locator("label", has_text=label).first.get_attribute("for")
    return page.locator(f'[id="{uid}"]').locator("xpath=..").locator("input").last


def set_text(page: Any, label: str, text: str) -> None:
    """Type ``text`` into the viser text input labelled ``label`` and press Enter."""
    # the label's row holds the input (its id is not the label's "for", unlike a slider's)
    box = page.locator("label", has_text=label).first.locator("xpath=../../..").locator("input")
    box.click()
    box.fill(text)
    box.press("Enter")


def set_number(page: Any, label: str, value: float | str) -> None:
    """Type a value into a slider's number box and press Enter."""
    box = number_box(page, label)
    box.click()
    box.fill(str(value))
    box.press("Enter")


def websocket_tab(url: str, stop: threading.Event) -> None:
    """A tab: viser's handshake (its version as subprotocol, then a first camera message,
    after which the server counts the client as connected), then read everything sent."""
    import msgspec
    import viser
    from viser._messages import ViewerCameraMessage
    from websockets.sync.client import connect

    ws = connect(url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None)  # type: ignore[list-item]
    cam = ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0), position=(-1.2, -6.4, 3.6), fov=1.0, near=0.01, far=100.0,
        image_height=720, image_width=1280, look_at=(1.1, -1.3, 1.3), up_direction=(0, 0, 1.0),
    )  # fmt: skip
    ws.send(msgspec.msgpack.encode(cam.as_serializable_dict()))
    while not stop.is_set():
        try:
            ws.recv(timeout=0.5)
        except TimeoutError:
            continue
        except Exception:
            break
    ws.close()
