"""Structure checks of a landing page (tools.landing_report): what every index.html must hold."""
from __future__ import annotations

import json
import re
from html.parser import HTMLParser


class _Scan(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags: dict[str, int] = {}
        self.srcs: list[str] = []
        self.hrefs: list[str] = []
        self.classes: list[str] = []
        self.replay_data: list[str] = []
        self._in_data = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags[tag] = self.tags.get(tag, 0) + 1
        if "src" in a:
            self.srcs.append(a["src"])
        if "href" in a:
            self.hrefs.append(a["href"])
        self.classes += (a.get("class") or "").split()
        self._in_data = tag == "script" and a.get("class") == "replay-data"

    def handle_endtag(self, tag):
        if tag == "script":
            self._in_data = False

    def handle_data(self, data):
        if self._in_data:
            self.replay_data.append(data)


def check_page(text: str, min_images: int = 4) -> _Scan:
    """Assert the page is one self-contained file a person reads: a summary table and the abort
    reasons, no raw JSON <pre> dump, every image a data: URI, no external address, the replay
    (SVG, slider, its data and script); returns the scan for further checks."""
    s = _Scan()
    s.feed(text)
    assert text.startswith("<!DOCTYPE html>")
    assert "<pre" not in text, "raw <pre> block on the page"
    assert not re.search(r'"runs":\s*\d', text.split("<script", 1)[0]), "a JSON dump in the page body"
    assert "summary" in s.classes and s.tags.get("table", 0) >= 2
    assert "<h2>Aborts</h2>" in text
    assert len(s.srcs) >= min_images and all(x.startswith("data:image/png;base64,") for x in s.srcs), s.srcs[:3]
    assert all(h.startswith("#") for h in s.hrefs), s.hrefs
    assert not re.search(r"https?://|//[a-z0-9.-]+\.[a-z]{2,}/", text, re.I), "external URL on the page"
    assert "replay" in s.classes and s.tags.get("svg", 0) >= 1 and "scrub" in s.classes
    assert "coopReplay" in text and s.replay_data
    for d in s.replay_data:
        data = json.loads(d)
        n = len(data["t"])
        assert n >= 2 and len(data["world_drone"]) == 2 * n and len(data["side"]) == 2 * n and len(data["mode"]) == n
    return s
