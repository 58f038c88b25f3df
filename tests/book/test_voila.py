"""The sliders as a stand-alone app: ``voila app/sliders.ipynb`` in a browser.

The test starts Voilà on a free port of 127.0.0.1, opens the app in headless
Chromium (the Debian package ``chromium``, driven by Playwright) with no
network, and checks that the page shows the controls and the plot and
nothing else (no code, no text). It then moves the gain slider, a target
slider and the gripper switch as a reader would, and checks after each that
the plot was redrawn (the PNG differs) for the new value. The time from the
release of the mouse to the new plot is measured in the page and printed (at
n = 60 it should stay within the 1 s that chapter 8 asks of a slider; times
are printed, not asserted). The server is stopped by its process id.
"""

from __future__ import annotations

import re
import sys

from tests.book.built_book import ROOT
from tests.book.live_server import browser_page, free_port, move, serve

APP = ROOT / "app" / "sliders.ipynb"

#: the two stylesheets that Voilà's page template links from a CDN; the same
#: Font Awesome 5 is in Voilà's own bundle, so the icons are drawn without them
TEMPLATE_CDN = (
    "https://cdn.jsdelivr.net/npm/@fortawesome/fontawesome-free@%5E5/css/all.min.css",
    "https://cdn.jsdelivr.net/npm/@fortawesome/fontawesome-free@%5E5/css/v4-shims.min.css",
)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _slider(page, label: str):
    label_ = page.locator(".widget-label", has_text=re.compile(f"^{re.escape(label)}$"))
    return page.locator(".widget-slider", has=label_)


def test_the_app_redraws_the_plot_when_a_slider_moves(capsys):
    assert APP.is_file()
    port = free_port()
    args = [
        sys.executable,
        "-m",
        "voila",
        str(APP.relative_to(ROOT)),
        "--no-browser",
        f"--port={port}",
        "--Voila.ip=127.0.0.1",
        "--Voila.port_retries=0",
    ]
    failed: list[str] = []
    with serve(args, port, cwd=ROOT), browser_page() as page:
        page.on("requestfailed", lambda r: failed.append(r.url))
        page.goto(f"http://127.0.0.1:{port}/")
        page.wait_for_selector(".widget-output img")

        # only the controls and the plot: no code, no text, one output
        assert page.locator(".jp-InputArea, .jp-InputPrompt").count() == 0
        assert page.locator(".jp-MarkdownOutput").count() == 0
        assert page.locator(".jp-Cell").count() == 1
        assert page.locator(".jp-Cell-outputArea > .jp-OutputArea-child").count() == 1
        assert page.locator(".jupyter-widgets-error-widget").count() == 0
        labels = page.locator(".widget-slider .widget-label").all_inner_texts()
        assert labels == [
            "n",
            "gain k",
            "node 1",
            "target x1",
            "target y1",
            "node 2",
            "target x2",
            "target y2",
        ]
        buttons = page.locator(".widget-toggle-buttons button")
        assert buttons.all_inner_texts() == [
            "two end grippers, law (11)",
            "anchored end + pose gripper, law (13)",
        ]
        # every line of text on the page is a control's label or value
        for line in page.locator("body").inner_text().splitlines():
            if line.strip():
                assert (
                    line in labels
                    or line == "grippers"
                    or _is_number(line)
                    or (line == "".join(buttons.all_inner_texts()))
                ), f"the page shows {line!r}"
        assert _slider(page, "n").locator(".widget-readout").inner_text() == "60"

        output = page.locator(".widget-output")
        plots = [output.locator("img").get_attribute("src")]
        times = {}

        def drag(label: str, dx: float, what: str) -> None:
            slider = _slider(page, label)
            old = slider.locator(".widget-readout").inner_text()
            t, before, after = move(page, output, slider, dx=dx)
            new = slider.locator(".widget-readout").inner_text()
            assert new != old, f"the {label} slider did not move"
            assert before == plots[-1] and after not in plots, f"{label}: the plot did not change"
            plots.append(after)
            times[f"{label} {old} -> {new}{what}"] = t

        drag("gain k", 30, "")
        drag("target y2", 10, "")
        # the targets come closer than the rod between them: the rod must bend hard,
        # and the run uses its whole step budget
        drag("target x2", -20, " (a hard run)")
        times["pose gripper, law (13)"], before, after = move(page, output, buttons.nth(1))
        assert before == plots[-1] and after not in plots, "the plot did not change"
        # with the pose gripper the first node and its target are greyed out
        for label in ("node 1", "target x1", "target y1"):
            assert _slider(page, label).locator(".noUi-target[disabled]").count() == 1
        assert _slider(page, "node 2").locator(".noUi-target[disabled]").count() == 0
        assert page.locator(".jupyter-widgets-error-widget").count() == 0

    slowest = max(times.values())
    verdict = "within" if slowest <= 1.0 else "ABOVE"
    with capsys.disabled():  # the measured times are printed even when the test passes
        print("\nVoilà app, n = 60: from releasing a control to the new plot in Chromium")
        for what, t in times.items():
            print(f"  {what:40s} {t:.2f} s")
        print(f"  slowest {slowest:.2f} s ({verdict} the 1 s a slider should take)")
    assert all(t > 0 for t in times.values())
    # the page fetched nothing from another host but Voilà's two redundant CDN stylesheets
    assert set(failed) <= set(TEMPLATE_CDN), f"requests that failed: {failed}"
