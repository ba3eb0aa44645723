"""Draw the screenshots of `fantrack review` in docs/ (review.png,
review-retracked.png, review-place.png) from the demo run, with Playwright
and Debian's Chromium:

    python docs/screenshots.py [--chromium /usr/bin/chromium]

The first picture is the demo run at the first frame where its wrist is
flagged and really off; the second is after dragging it back to its true
place there and re-tracking forward; the third is a new input waiting for its
start points.
"""
import argparse
import contextlib
import os
import shutil
import tempfile

from playwright.sync_api import sync_playwright

from fantrack import synthetic
from fantrack.cli import main
from fantrack.review.server import ReviewServer
from fantrack.review.session import ReviewSession

HERE = os.path.dirname(os.path.abspath(__file__))


def frame_drawn(page):
    """Wait until the frame on the page has its picture, and it is drawn."""
    page.wait_for_function("window.fantrackReview.frameLoaded", timeout=60_000)
    page.wait_for_timeout(300)


def wait(page, version):
    page.wait_for_function(f"!window.fantrackReview.busy && "
                           f"window.fantrackReview.state.version > {version}", timeout=60_000)
    return page.evaluate("window.fantrackReview.state.version")


@contextlib.contextmanager
def served_page(session, chromium):
    """A browser page on ``session`` served, ready; everything stopped after."""
    server = ReviewServer(session)
    server.quiet = True
    server.start()
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1280, "height": 760}, bypass_csp=True)
            page.goto(server.url)
            page.wait_for_function("window.fantrackReview && window.fantrackReview.ready")
            yield page
            browser.close()
    finally:
        server.stop()
        session.store.close()


def shoot(chromium):
    work = tempfile.mkdtemp()
    try:
        run = os.path.join(work, "fantrack-demo")
        assert main(["demo", "--out", run, "--quiet"]) == 0
        truth = synthetic.runner(length=120, seed=0).points
        session = ReviewSession.of_run(run)
        with served_page(session, chromium) as page:
            wrist = session.names.index("wrist")
            page.keyboard.press(str(wrist + 1))
            # the first flagged stretch where the wrist really is off (> 4 px)
            shown = page.evaluate(f"window.fantrackReview.tracks[{wrist}]")
            for _ in range(20):
                page.keyboard.press("n")
                frame = page.evaluate("window.fantrackReview.frame")
                x, y = shown["x"][frame], shown["y"][frame]
                if x is not None and ((x - truth[frame, wrist, 0]) ** 2
                                      + (y - truth[frame, wrist, 1]) ** 2) > 16:
                    break
            frame_drawn(page)
            page.screenshot(path=os.path.join(HERE, "review.png"))
            shown = page.evaluate(f"window.fantrackReview.tracks[{wrist}]")
            (sx, sy), (ex, ey) = (page.evaluate(f"window.fantrackReview.screenOf({x}, {y})")
                                  for x, y in ((shown["x"][frame], shown["y"][frame]),
                                               tuple(truth[frame, wrist])))
            page.mouse.move(sx, sy)
            page.mouse.down()
            page.mouse.move(ex, ey, steps=8)
            page.mouse.up()
            version = wait(page, 0)
            page.keyboard.press("f")
            wait(page, version)
            page.keyboard.press("Shift+ArrowRight")
            frame_drawn(page)
            page.screenshot(path=os.path.join(HERE, "review-retracked.png"))

        placing = ReviewSession.of_input(os.path.join(run, "input.mkv"),
                                         os.path.join(work, "new-run"))
        with served_page(placing, chromium) as page:
            for x, y in truth[0][:4]:
                sx, sy = page.evaluate(f"window.fantrackReview.screenOf({x}, {y})")
                page.mouse.click(sx, sy)
            frame_drawn(page)
            page.screenshot(path=os.path.join(HERE, "review-place.png"))
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--chromium", default=shutil.which("chromium") or "/usr/bin/chromium")
    shoot(parser.parse_args().chromium)
