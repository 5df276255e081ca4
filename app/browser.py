"""Driving the dashboard from headless Chromium (the browser tests and the latency benchmark).

Debian's ``/usr/bin/chromium``; Playwright cannot download browsers on these machines.
"""

from __future__ import annotations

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


def set_number(page: Any, label: str, value: float | str) -> None:
    """Type a value into a slider's number box and press Enter."""
    box = number_box(page, label)
    box.click()
    box.fill(str(value))
    box.press("Enter")
