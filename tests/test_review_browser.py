"""`fantrack review` end to end in a real browser: Playwright driving
Chromium (Debian's, `apt-get install chromium`; Playwright cannot download
its own here). Opening a run, stepping to a flagged frame, dragging the point
back, re-tracking, saving: the saved points.csv changes at the corrected
point and after it, and nowhere before it."""
import contextlib
import csv
import os
import shutil

import numpy as np
import pytest

from fantrack.review.server import ReviewServer
from fantrack.review.session import ReviewSession

from review_runs import SLIP_AT, SLIP_POINT, slipped_run

CHROMIUM = os.environ.get("FANTRACK_CHROMIUM") or shutil.which("chromium") \
    or shutil.which("chromium-browser")
# CI installs both; elsewhere these tests wait for them.
needed = os.environ.get("CI") == "true"
if not needed:
    pytest.importorskip("playwright.sync_api")
    if CHROMIUM is None:
        pytest.skip("no Chromium (apt-get install chromium)", allow_module_level=True)
from playwright.sync_api import sync_playwright  # noqa: E402


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM,
                                     args=["--no-sandbox", "--disable-gpu"])
        yield chromium
        chromium.close()


@pytest.fixture
def review(tmp_path, browser):
    run, seq = slipped_run(str(tmp_path))
    server = ReviewServer(ReviewSession.of_run(run))
    server.quiet = True
    server.start()
    # (the page's CSP forbids eval, which Playwright's wait_for_function uses)
    page = browser.new_page(viewport={"width": 1280, "height": 800}, bypass_csp=True)
    errors = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.goto(server.url)
    page.wait_for_function("window.fantrackReview && window.fantrackReview.ready")
    yield page, server, run, seq
    page.close()
    server.stop()
    server.session.store.close()
    assert errors == []


def read_rows(path):
    with open(path, newline="") as fh:
        return {(int(r["frame"]), r["point"]): r for r in csv.DictReader(fh)}


def drag(page, start, end):
    (sx, sy), (ex, ey) = (page.evaluate(f"window.fantrackReview.screenOf({x}, {y})")
                          for x, y in (start, end))
    page.mouse.move(sx, sy)
    page.mouse.down()
    page.mouse.move((sx + ex) / 2, (sy + ey) / 2, steps=4)
    page.mouse.move(ex, ey, steps=4)
    page.mouse.up()


def wait_idle(page, version_above):
    page.wait_for_function(f"!window.fantrackReview.busy && "
                           f"window.fantrackReview.state.version > {version_above}",
                           timeout=60_000)
    return page.evaluate("window.fantrackReview.state.version")


def test_correct_a_flagged_point_retrack_and_save(review):
    page, server, run, seq = review
    before = read_rows(os.path.join(run, "points.csv"))
    j = seq.names.index(SLIP_POINT)
    page.keyboard.press(str(j + 1))                      # select the ankle
    assert page.evaluate("window.fantrackReview.selected") == j
    page.keyboard.press("n")                             # its first flagged frame
    assert page.evaluate("window.fantrackReview.frame") == SLIP_AT
    assert page.inner_text("#frame-label") == f"frame {SLIP_AT} / 47"
    shown = page.evaluate(f"window.fantrackReview.tracks[{j}]")
    start = (shown["x"][SLIP_AT], shown["y"][SLIP_AT])
    truth = tuple(float(v) for v in seq.points[SLIP_AT, j])
    drag(page, start, truth)
    version = wait_idle(page, 0)
    placed = page.evaluate(f"window.fantrackReview.tracks[{j}]")
    assert placed["status"][SLIP_AT] == 0                # manual
    assert np.hypot(placed["x"][SLIP_AT] - truth[0], placed["y"][SLIP_AT] - truth[1]) < 1.0
    page.keyboard.press("f")                             # re-track forward
    version = wait_idle(page, version)
    assert "re-track ankle forward" in page.inner_text("#message")
    assert "still flagged" in page.inner_text("#message")
    # the stretch it re-solved is marked, and every point's flags are the server's
    changed = page.evaluate("window.fantrackReview.changed")
    assert changed and all(name == SLIP_POINT and SLIP_AT < start < stop <= 48
                           for name, start, stop in changed)
    shown = page.evaluate("window.fantrackReview.tracks.map((p) => p.flag)")
    assert shown == [q["flag"] for q in server.session.tracks()["points"]]
    page.keyboard.press("Control+s")
    page.wait_for_function("!window.fantrackReview.busy && !window.fantrackReview.state.dirty",
                           timeout=60_000)
    assert page.inner_text("#save") == "save"
    after = read_rows(os.path.join(run, "points.csv"))
    changed = sorted(k for k in after if after[k] != before[k])
    assert changed and changed[0] == (SLIP_AT, SLIP_POINT)
    assert {name for _, name in changed} == {SLIP_POINT}
    assert all(t >= SLIP_AT for t, _ in changed)
    assert after[SLIP_AT, SLIP_POINT]["status"] == "manual"
    # the re-tracked frames follow the ankle again
    err = [np.hypot(float(after[t, SLIP_POINT]["x"]) - seq.points[t, j, 0],
                    float(after[t, SLIP_POINT]["y"]) - seq.points[t, j, 1])
           for t in range(SLIP_AT + 1, 48)]
    assert np.median(err) < 1.5
    with open(os.path.join(run, "edits.csv"), newline="") as fh:
        edits = list(csv.DictReader(fh))
    assert [(e["frame"], e["point"]) for e in edits] == [(str(SLIP_AT), SLIP_POINT)]


def test_undo_redo_keys_and_stepping(review):
    page, server, run, seq = review
    page.keyboard.press("End")
    assert page.evaluate("window.fantrackReview.frame") == 47
    page.keyboard.press("Home")
    page.keyboard.press("Shift+ArrowRight")
    page.keyboard.press("ArrowRight")
    assert page.evaluate("window.fantrackReview.frame") == 11
    # the frame stepped to arrives and is drawn (what the documentation's screenshots wait for)
    page.wait_for_function("window.fantrackReview.frameLoaded", timeout=10_000)
    page.keyboard.press("1")                             # the head
    shown = page.evaluate("window.fantrackReview.tracks[0]")
    old = (shown["x"][11], shown["y"][11])
    drag(page, old, (old[0] + 12, old[1] - 7))
    version = wait_idle(page, 0)
    moved = page.evaluate("window.fantrackReview.tracks[0]")
    assert abs(moved["x"][11] - (old[0] + 12)) < 1.0 and moved["status"][11] == 0
    page.keyboard.press("Control+z")
    version = wait_idle(page, version)
    back = page.evaluate("window.fantrackReview.tracks[0]")
    assert (back["x"][11], back["y"][11]) == old
    page.keyboard.press("Control+Shift+z")
    wait_idle(page, version)
    assert page.evaluate("window.fantrackReview.tracks[0]")["status"][11] == 0
    # the scrubber and the timeline seek too
    page.fill("#scrub", "30")
    assert page.evaluate("window.fantrackReview.frame") == 30
    box = page.locator("#timeline").bounding_box()
    label = 72                                  # the names' column
    page.mouse.click(box["x"] + label + (box["width"] - label) * 0.5, box["y"] + 5)
    assert abs(page.evaluate("window.fantrackReview.frame") - 24) <= 1


def test_a_second_tab_sees_the_first_tabs_change_and_cannot_overwrite_it(review, browser):
    page, server, run, seq = review
    other = browser.new_page(bypass_csp=True)
    other.goto(server.url)
    other.wait_for_function("window.fantrackReview && window.fantrackReview.ready")
    page.keyboard.press("1")
    shown = page.evaluate("window.fantrackReview.tracks[0]")
    drag(page, (shown["x"][0], shown["y"][0]), (shown["x"][0] + 9, shown["y"][0]))
    wait_idle(page, 0)
    # the other tab, still on version 0, drags too: refused, then reloaded
    other.evaluate("window.fantrackReview.state.version")
    drag(other, (shown["x"][0], shown["y"][0]), (shown["x"][0] - 9, shown["y"][0]))
    other.wait_for_function("document.querySelector('#message').classList.contains('error')")
    assert "changed since version 0" in other.inner_text("#message")
    other.wait_for_function("window.fantrackReview.state.version === 1")
    x = server.session.arrays["points"][0, 0, 0]
    assert abs(x - (shown["x"][0] + 9)) < 1.0
    other.close()


def test_zoom_and_pan_move_the_view_and_keep_the_point_under_the_cursor(review):
    page, server, run, seq = review
    shown = page.evaluate("window.fantrackReview.tracks[0]")
    x, y = shown["x"][0], shown["y"][0]
    sx, sy = page.evaluate(f"window.fantrackReview.screenOf({x}, {y})")
    other = page.evaluate(f"window.fantrackReview.screenOf({x + 50}, {y})")
    page.mouse.move(sx, sy)
    page.mouse.wheel(0, -300)                       # zoom in around the head
    page.wait_for_timeout(100)
    sx2, sy2 = page.evaluate(f"window.fantrackReview.screenOf({x}, {y})")
    other2 = page.evaluate(f"window.fantrackReview.screenOf({x + 50}, {y})")
    assert abs(sx2 - sx) < 1 and abs(sy2 - sy) < 1
    assert other2[0] - sx2 > 1.4 * (other[0] - sx)
    # a drag away from any point pans
    page.mouse.move(sx + 200, sy + 150)
    page.mouse.down()
    page.mouse.move(sx + 260, sy + 110, steps=4)
    page.mouse.up()
    sx3, sy3 = page.evaluate(f"window.fantrackReview.screenOf({x}, {y})")
    assert abs(sx3 - sx2 - 60) < 1 and abs(sy3 - sy2 + 40) < 1
    assert server.session.version == 0                # looking changes nothing
    page.keyboard.press("0")                          # fit again (the layout may have settled)
    fitted = page.evaluate(f"window.fantrackReview.screenOf({x}, {y})")
    assert abs(fitted[0] - sx) < 3 and abs(fitted[1] - sy) < 3


@contextlib.contextmanager
def placing_page(tmp_path, browser, frames, **page_options):
    """The page for a new input of ``frames``, waiting for its start points:
    (page, session); the run goes to ``tmp_path / "run"``."""
    np.save(tmp_path / "clip.npy", frames)
    session = ReviewSession.of_input(str(tmp_path / "clip.npy"), str(tmp_path / "run"))
    server = ReviewServer(session)
    server.quiet = True
    server.start()
    page = browser.new_page(bypass_csp=True, **page_options)
    try:
        page.goto(server.url)
        page.wait_for_function("window.fantrackReview && window.fantrackReview.ready")
        yield page, session
    finally:
        page.close()
        server.stop()
        session.store.close()


def click_at(page, x, y):
    """Click the frame at image (x, y)."""
    page.mouse.click(*page.evaluate(f"window.fantrackReview.screenOf({x}, {y})"))


def test_a_new_input_is_placed_by_clicks_and_tracked_from_the_page(tmp_path, browser):
    from fantrack import synthetic
    seq = synthetic.runner(length=30, seed=6)
    with placing_page(tmp_path, browser, seq.frames,
                      viewport={"width": 1280, "height": 800}) as (page, session):
        assert page.is_visible("#place-panel") and not page.is_visible("#points-panel")
        for x, y in seq.points[0][:3]:                  # head, shoulder, elbow by the preset
            click_at(page, x, y)
        page.fill("#point-name", "hand")                # a name of one's own
        click_at(page, *seq.points[0][3])
        assert page.locator("#placed li").count() == 4
        boxes = page.evaluate("window.fantrackReview.labels")   # no label on another
        assert len(boxes) >= 3
        assert not any(A[0] < B[2] and B[0] < A[2] and A[1] < B[3] and B[1] < A[3]
                       for k, A in enumerate(boxes) for B in boxes[k + 1:])
        page.click("#track")
        page.wait_for_function("window.fantrackReview.state.mode === 'review' && "
                               "!window.fantrackReview.busy", timeout=120_000)
        assert page.is_visible("#points-panel")
        assert session.names == ("head", "shoulder", "elbow", "hand")
        err = np.hypot(*(session.arrays["points"][:, 0] - seq.points[:, 0]).T)
        assert np.median(err) < 2.0
        assert os.path.isfile(tmp_path / "run" / "points.csv")


def test_points_placed_in_a_later_frame_too_are_keyframes(tmp_path, browser):
    from fantrack import Status, synthetic
    seq = synthetic.runner(length=40, seed=4)
    with placing_page(tmp_path, browser, seq.frames,
                      viewport={"width": 1280, "height": 800}) as (page, session):
        for x, y in seq.points[0][:3]:                  # head, shoulder, elbow on frame 0
            click_at(page, x, y)
        page.keyboard.press("End")                      # the last frame: the same three again
        page.wait_for_function("window.fantrackReview.frame === 39")
        assert page.input_value("#point-name") == "head"
        for x, y in seq.points[39][:3]:
            click_at(page, x, y)
        assert page.input_value("#point-name") == ""    # every point placed here
        assert page.locator("#placed li").count() == 6
        assert "elbow in frame 39" in page.inner_text("#placed")
        page.click("#track")
        page.wait_for_function("window.fantrackReview.state.mode === 'review' && "
                               "!window.fantrackReview.busy", timeout=120_000)
        status = session.arrays["status"]
        assert np.all(status[39] == Status.MANUAL) and np.all(status[0] == Status.MANUAL)
        assert not np.any(status[1:39] == Status.MANUAL)
        err = np.hypot(*(session.arrays["points"][39] - seq.points[39, :3]).T)
        assert err.max() < 1.0


def test_placing_shows_only_what_placing_needs(tmp_path, browser):
    with placing_page(tmp_path, browser, np.zeros((5, 64, 80), np.uint8)) as (page, _):
        for button in ("#retrack-fwd", "#retrack-back", "#remove", "#undo", "#save", "#next",
                       "#next-flagged"):
            assert not page.is_visible(button), button
        assert page.is_visible("#track") and page.is_disabled("#track")   # nothing placed yet


def test_the_page_works_under_its_own_content_security_policy(tmp_path, browser):
    """The other tests bypass the page's CSP (Playwright's waits evaluate strings);
    this one keeps it, so that a script or style the policy refuses would show."""
    import time
    run, seq = slipped_run(str(tmp_path))
    server = ReviewServer(ReviewSession.of_run(run))
    server.quiet = True
    server.start()
    page = browser.new_page()
    messages = []
    page.on("console", lambda m: messages.append(m.text))
    page.on("pageerror", lambda exc: messages.append(str(exc)))
    try:
        page.goto(server.url)
        end = time.monotonic() + 20
        while not page.evaluate("window.fantrackReview ? window.fantrackReview.ready : false"):
            assert time.monotonic() < end, messages
            time.sleep(0.05)
        page.keyboard.press("ArrowRight")
        assert page.evaluate("window.fantrackReview.frame") == 1
        assert page.inner_text("#frame-label") == "frame 1 / 47"
        assert not [m for m in messages if "Content Security Policy" in m or "Refused" in m]
        assert page.evaluate("document.querySelector('#timeline').style.height") != ""
    finally:
        page.close()
        server.stop()
        server.session.store.close()


def test_play_steps_through_the_frames_and_pause_or_a_key_stops_it(review):
    page, server, run, seq = review
    page.select_option("#speed", "50")
    page.click("#play")
    page.wait_for_function("window.fantrackReview.frame >= 5", timeout=20_000)
    assert page.evaluate("window.fantrackReview.playing")
    page.click("#play")                                   # pause
    stopped = page.evaluate("window.fantrackReview.frame")
    page.wait_for_timeout(300)
    assert page.evaluate("window.fantrackReview.frame") == stopped
    assert page.inner_text("#play") == "play"
    page.keyboard.press(" ")                              # space plays again
    page.wait_for_function(f"window.fantrackReview.frame > {stopped}", timeout=20_000)
    page.keyboard.press("ArrowLeft")                      # any other key pauses
    assert not page.evaluate("window.fantrackReview.playing")


def test_the_labels_on_the_frame_never_sit_on_each_other(review):
    page, server, run, seq = review
    for frame in (0, 40, 80):
        page.evaluate(f"document.getElementById('scrub').value = {frame}")
        page.dispatch_event("#scrub", "input")
        boxes = page.evaluate("window.fantrackReview.labels")
        assert len(boxes) >= 3
        for a in range(len(boxes)):
            for b in range(a + 1, len(boxes)):
                A, B = boxes[a], boxes[b]
                assert not (A[0] < B[2] and B[0] < A[2] and A[1] < B[3] and B[1] < A[3]), frame


def test_a_scale_bar_an_origin_and_an_x_axis_marked_on_the_frame_are_saved(review):
    import json
    page, server, run, seq = review

    def click(x, y):
        sx, sy = page.evaluate(f"window.fantrackReview.screenOf({x}, {y})")
        page.mouse.click(sx, sy)

    version = page.evaluate("window.fantrackReview.state.version")
    page.fill("#bar-mm", "25")
    page.click("#cal-bar")
    click(20, 30)
    click(120, 30)                                        # 100 px = 25 mm
    version = wait_idle(page, version)                    # (each one saves the run)
    page.click("#cal-origin")
    click(50, 60)
    version = wait_idle(page, version)
    page.click("#cal-axis")
    (ax, ay), (bx, by) = (page.evaluate(f"window.fantrackReview.screenOf({x}, {y})")
                          for x, y in ((50, 60), (50, 160)))
    page.mouse.move(ax, ay)
    page.mouse.down()
    page.mouse.move(bx, by, steps=4)
    page.mouse.up()
    version = wait_idle(page, version)
    with open(os.path.join(run, "result.json")) as fh:
        saved = json.load(fh)["calibration"]
    assert saved["mm_per_px"] == pytest.approx(0.25, rel=0.02)
    assert saved["origin_px"] == pytest.approx([50, 60], abs=2.5)     # (a screen pixel)
    assert saved["x_axis_deg"] == pytest.approx(90, abs=1.5)
    with open(os.path.join(run, "kinematics.csv")) as fh:
        assert "_x[mm]" in fh.readline()
    assert "mm/px" in page.inner_text("#calibration-text")
    page.click("#cal-clear")
    wait_idle(page, version)
    with open(os.path.join(run, "kinematics.csv")) as fh:
        assert "_x[px]" in fh.readline()
    assert page.evaluate("window.fantrackReview.state.calibration") is None
