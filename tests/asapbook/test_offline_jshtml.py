"""asapbook.figures.offline_jshtml: matplotlib's animation player with nothing fetched from a network.

The reference is matplotlib's own ``to_jshtml()`` of the same animation: the
offline player must carry the same frames, the same slider and the same
buttons (same handlers), but no web address and no Font Awesome icon.
"""

from __future__ import annotations

import re
from html.parser import HTMLParser

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.animation import FuncAnimation

import asap
from asap import plots
from asapbook import figures

FRAME = re.compile(r'frames\[(\d+)\] = "(data:image/png;base64,[^"]*)"')


class _Player(HTMLParser):
    """Buttons (with their handlers and icons), inputs, links and images of a player."""

    def __init__(self) -> None:
        super().__init__()
        self.buttons: list[dict] = []
        self.inputs: list[dict] = []
        self.links: list[dict] = []
        self.icons: list[str] = []
        self._in_button = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "button":
            self.buttons.append(
                {"onclick": a.get("onclick"), "title": a.get("title"), "svg": 0, "i": 0}
            )
            self._in_button = True
        elif tag == "input":
            self.inputs.append(a)
        elif tag == "link":
            self.links.append(a)
        elif tag in ("svg", "i") and self._in_button:
            self.buttons[-1]["svg" if tag == "svg" else "i"] += 1
        if tag == "i":
            self.icons.append(a.get("class", ""))

    def handle_endtag(self, tag):
        if tag == "button":
            self._in_button = False


def _parse(html: str) -> _Player:
    p = _Player()
    p.feed(html)
    p.close()
    return p


def _frames(html: str) -> dict[int, str]:
    # the frames are written over continued lines ("\" + newline)
    return {int(k): v for k, v in FRAME.findall(html.replace("\\\n", ""))}


@pytest.fixture(scope="module")
def anim():
    fig, ax = plt.subplots(figsize=(2, 1.5), dpi=40)
    (line,) = ax.plot([0, 1], [0, 0])
    ax.set_ylim(-1, 5)

    def draw(i):
        line.set_ydata([0, i])
        return (line,)

    a = FuncAnimation(fig, draw, frames=4, interval=50)
    yield a
    plt.close(fig)


def test_no_web_address_and_no_font_awesome(anim):
    raw = anim.to_jshtml()
    assert "font-awesome" in raw and re.search(r"https?://", raw)  # what matplotlib gives
    html = figures.offline_jshtml(anim)
    assert not re.search(r"https?://", html, re.IGNORECASE)
    assert "font-awesome" not in html and 'class="fa' not in html
    assert not _parse(html).links
    assert not re.search(r"""(?:src|href)\s*=\s*["']//""", html)


def test_same_frames_slider_and_buttons(anim):
    raw, html = anim.to_jshtml(), figures.offline_jshtml(anim)
    frames_raw, frames = _frames(raw), _frames(html)
    assert sorted(frames) == [0, 1, 2, 3]
    assert frames == frames_raw
    assert len(set(frames.values())) == 4  # four different pictures
    p_raw, p = _parse(raw), _parse(html)
    sliders = [i for i in p.inputs if i.get("type") == "range"]
    assert len(sliders) == 1 and "new Array(4)" in html  # the script sizes the slider to the frames
    assert sliders == [i for i in p_raw.inputs if i.get("type") == "range"]
    assert [i.get("value") for i in p.inputs if i.get("type") == "radio"] == [
        "once",
        "loop",
        "reflect",
    ]
    # the nine buttons keep their order, titles and handlers; each shows one drawn icon
    assert len(p.buttons) == 9
    assert [(b["onclick"], b["title"]) for b in p.buttons] == [
        (b["onclick"], b["title"]) for b in p_raw.buttons
    ]
    assert all(b["svg"] == 1 and b["i"] == 0 for b in p.buttons)
    assert all(b["i"] == 1 for b in p_raw.buttons)
    # the player's script is untouched: everything but the head and the icons is the same
    strip = lambda h: re.sub(r"<i [^>]*></i>|<svg.*?</svg>", "", h, flags=re.DOTALL)
    assert strip(html).lstrip() == strip(raw[raw.index("<script") :])


def test_reverse_play_is_the_mirrored_play_icon(anim):
    html = figures.offline_jshtml(anim)
    svgs = re.findall(r"<svg.*?</svg>", html, flags=re.DOTALL)
    titles = [b["title"] for b in _parse(html).buttons]
    play, back = svgs[titles.index("Play")], svgs[titles.index("Play backwards")]
    assert 'transform="scale(-1 1)' in back and "transform" not in play
    assert re.sub(r' transform="[^"]*"', "", back) == play


def test_keyword_arguments_reach_to_jshtml():
    fig, ax = plt.subplots(figsize=(1, 1), dpi=20)
    (line,) = ax.plot([0, 1], [0, 0])
    fresh = FuncAnimation(
        fig, lambda i: line.set_ydata([0, i]), frames=2
    )  # repeats: "loop" by default
    html = figures.offline_jshtml(fresh, default_mode="once")
    plt.close(fig)
    checked = re.findall(r'value="(\w+)"[^>]*\n?\s*checked', html)
    assert checked == ["once"]
    assert 'value="loop"' in html and not re.findall(r'value="loop"[^>]*\n?\s*checked', html)


def test_an_animation_of_a_run_plays_offline():
    rest = asap.straight_rod(8, 1.0)
    ctrl = asap.ShapeController(rest, [3], asap.Rig(gripped=[0, 7]))
    plant = asap.ARAPRod(rest, [0, 7])
    rec = asap.simulate(ctrl, plant, rest[[3]] + [0.0, 0.05], steps=5)
    a = plots.animate(rec, frames=3)
    html = figures.offline_jshtml(a)
    assert len(_frames(html)) == 3
    assert not re.search(r"https?://", html)


class _FakeAnimation:
    def __init__(self, html: str) -> None:
        self.html = html

    def to_jshtml(self, **kw):
        return self.html


def test_an_icon_it_cannot_draw_is_an_error():
    with pytest.raises(ValueError, match="fa-rocket"):
        figures.offline_jshtml(_FakeAnimation('<button><i class="fa fa-rocket"></i></button>'))


def test_a_remaining_web_address_is_an_error():
    with pytest.raises(ValueError, match="network"):
        figures.offline_jshtml(_FakeAnimation('<img src="https://example.org/frame.png">'))
    with pytest.raises(ValueError, match="network"):
        figures.offline_jshtml(_FakeAnimation('<script src="//cdn.example.org/x.js"></script>'))
    np.testing.assert_equal(figures.offline_jshtml(_FakeAnimation("<p>ok</p>")), "<p>ok</p>")
