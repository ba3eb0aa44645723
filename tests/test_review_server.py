"""`fantrack review`'s HTTP server (fantrack.review.server): who may use it,
what each endpoint answers, and that no request, however malformed, is
answered with a 500 or reaches outside the run folder."""
import csv
import http.client
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from fantrack.review.server import MAX_BODY, ReviewServer
from fantrack.review.session import ReviewSession

from review_runs import SLIP_AT, SLIP_POINT, slipped_run


@pytest.fixture(scope="module")
def made_run(tmp_path_factory):
    return slipped_run(str(tmp_path_factory.mktemp("review")))


@pytest.fixture
def served(made_run, tmp_path):
    """A copy of the run (its frames stay where they are), served."""
    run = str(tmp_path / "run")
    shutil.copytree(made_run[0], run)
    server = ReviewServer(ReviewSession.of_run(run), port=0)
    server.quiet = True
    server.start()
    yield server
    server.stop()
    server.session.store.close()


def request(server, method, path, body=None, headers=None, token=True, raw=None):
    """(status, headers, bytes) of one request; the token in its header unless told."""
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=30)
    sent = {"Host": f"127.0.0.1:{server.port}"}
    if token:
        sent["X-Fantrack-Token"] = server.token
    if body is not None:
        raw = json.dumps(body).encode()
        sent["Content-Type"] = "application/json"
    if raw is not None:
        sent["Content-Length"] = str(len(raw))
    sent.update(headers or {})
    conn.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
    for key, value in sent.items():
        if value is not None:
            conn.putheader(key, value)
    conn.endheaders(raw)
    reply = conn.getresponse()
    data = reply.read()
    conn.close()
    return reply.status, dict(reply.getheaders()), data


def get_json(server, path):
    status, _, data = request(server, "GET", path)
    assert status == 200, data
    return json.loads(data)


# ------------------------------------------------------------------ who may ask
def test_without_the_token_everything_is_refused(served):
    for path in ("/", "/api/state", "/api/tracks", "/api/frame/0.jpg", "/static/review.js",
                 "/files/points.csv"):
        status, _, data = request(served, "GET", path, token=False)
        assert status == 403 and b"token" in data, path
        assert request(served, "GET", path, headers={"X-Fantrack-Token": "0" * 48},
                       token=False)[0] == 403
    assert request(served, "POST", "/api/move", body={"version": 0}, token=False)[0] == 403
    # in the query, as the printed address has it
    assert request(served, "GET", f"/api/state?token={served.token}", token=False)[0] == 200
    assert served.url == f"http://127.0.0.1:{served.port}/?token={served.token}"


@pytest.mark.parametrize("host", ["evil.example:{port}", "127.0.0.1:1", "attacker.com",
                                  "", None, "127.0.0.1.evil.com:{port}"])
def test_a_foreign_host_is_refused_even_with_the_token(served, host):
    """DNS rebinding: a page of another site that resolves to 127.0.0.1 sends
    its own name as Host."""
    value = None if host is None else host.format(port=served.port)
    status, _, data = request(served, "GET", "/api/state", headers={"Host": value})
    assert status == 403 and b"Host" in data
    assert request(served, "GET", "/api/state",
                   headers={"Host": f"localhost:{served.port}"})[0] == 200


def test_a_foreign_origin_cannot_post(served):
    status, _, _ = request(served, "POST", "/api/undo", body={"version": 0},
                           headers={"Origin": "http://evil.example"})
    assert status == 403
    status, _, data = request(served, "POST", "/api/undo", body={"version": 0},
                              headers={"Origin": f"http://127.0.0.1:{served.port}"})
    assert status == 400 and b"nothing to undo" in data


def test_the_server_listens_on_loopback_only(served):
    assert served.server_address[0] == "127.0.0.1"


# ------------------------------------------------------------------ endpoints
def test_the_page_and_its_files(served):
    status, headers, page = request(served, "GET", "/")
    assert status == 200 and headers["Content-Type"].startswith("text/html")
    assert f'data-token="{served.token}"'.encode() in page
    assert b"{{TOKEN}}" not in page
    assert "default-src 'self'" in headers["Content-Security-Policy"]
    for name, kind in (("review.js", "text/javascript"), ("review.css", "text/css")):
        status, headers, data = request(served, "GET", f"/static/{name}")
        assert status == 200 and headers["Content-Type"].startswith(kind) and len(data) > 1000
    assert request(served, "GET", "/static/nothing.js")[0] == 404


def test_state_and_tracks_describe_the_run(served, made_run):
    _, seq = made_run
    state = get_json(served, "/api/state")
    assert state["mode"] == "review" and state["version"] == 0
    assert state["names"] == list(seq.names) and state["n_frames"] == 48
    assert (state["width"], state["height"]) == (512, 512) and state["fps"] == 100.0
    assert "points.csv" in state["files"]
    tracks = get_json(served, "/api/tracks")["points"]
    j = seq.names.index(SLIP_POINT)
    ankle = tracks[j]
    assert ankle["name"] == SLIP_POINT and len(ankle["x"]) == 48
    assert ankle["flag"][SLIP_AT:] == ["doubtful"] * (48 - SLIP_AT)
    assert ankle["status"][0] == 0 and ankle["confidence"][0] == 1.0
    session = served.session
    assert ankle["x"][30] == round(float(session.arrays["points"][30, j, 0]), 2)


def test_changes_and_a_part_of_a_track(served):
    body = {"version": 0, "frame": 5, "point": "head", "x": 10.0, "y": 10.0}
    assert request(served, "POST", "/api/move", body=body)[0] == 200
    assert get_json(served, "/api/changes?since=0") == {"version": 1,
                                                        "spans": [["head", 5, 6]]}
    part = get_json(served, "/api/tracks?point=head&start=5&stop=6")
    assert part["start"] == 5 and part["points"][0]["x"] == [10.0]
    assert part["points"][0]["status"] == [0]
    assert get_json(served, "/api/state")["changed"] == [["head", 5, 6]]   # marked re-solved
    # Every point over those frames: a point moved changes its neighbours' flags there.
    every = get_json(served, "/api/tracks?start=5&stop=6")
    assert every["start"] == 5 and [q["name"] for q in every["points"]] == list(
        served.session.names)
    assert all(len(q["flag"]) == 1 for q in every["points"])
    assert every["points"][0]["x"] == [10.0]
    for query in ("/api/tracks?start=-1", "/api/tracks?stop=0&start=3"):
        status, _, data = request(served, "GET", query)
        assert status == 400 and b"error" in data, query
    for query in ("/api/changes", "/api/changes?since=x", "/api/changes?since=1&since=2",
                  "/api/tracks?point=nose", "/api/tracks?point=head&start=-1",
                  "/api/tracks?point=head&start=9&stop=2", "/api/tracks?point=head&stop=1e3"):
        status, _, data = request(served, "GET", query)
        assert status == 400 and b"error" in data, query


def test_a_frame_is_its_picture(served, made_run):
    _, seq = made_run
    for t in (0, 31, 47):
        status, headers, data = request(served, "GET", f"/api/frame/{t}.jpg")
        assert status == 200 and headers["Content-Type"] == "image/jpeg"
        picture = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
        assert np.mean(np.abs(picture.astype(float) - seq.frames[t])) < 3.0
    for path in ("/api/frame/48.jpg", "/api/frame/999999999.jpg", "/api/frame/-1.jpg",
                 "/api/frame/1.png", "/api/frame/x.jpg"):
        assert request(served, "GET", path)[0] == 404, path


def test_run_files_are_served_and_nothing_outside_the_run(served, tmp_path):
    status, headers, data = request(served, "GET", "/files/points.csv")
    run = served.session.run_dir
    assert status == 200 and data == open(os.path.join(run, "points.csv"), "rb").read()
    assert "attachment" in headers["Content-Disposition"]
    secret = tmp_path / "secret.txt"
    secret.write_text("not yours")
    os.symlink(secret, os.path.join(run, "link.txt"))
    for path in ("/files/../secret.txt", "/files/%2e%2e/secret.txt", "/files/..%2fsecret.txt",
                 "/files/link.txt", "/files//etc/passwd", "/files/.review-autosave.npz",
                 "/static/../reviewserver.py", "/static/%2e%2e/reviewserver.py",
                 "/../../etc/passwd", "/files/", f"/files/{'a' * 300}"):
        status, _, data = request(served, "GET", path)
        assert status == 404 and b"not yours" not in data and b"root:" not in data, path
    # a listed file replaced by a link to outside the folder is refused too
    os.unlink(os.path.join(run, "points_dlc.csv"))
    os.symlink(secret, os.path.join(run, "points_dlc.csv"))
    status, _, data = request(served, "GET", "/files/points_dlc.csv")
    assert status == 404 and b"not yours" not in data


def test_a_correction_retrack_and_save_over_http(served, made_run):
    _, seq = made_run
    j = seq.names.index(SLIP_POINT)
    x, y = (float(v) for v in seq.points[SLIP_AT, j])
    status, _, data = request(served, "POST", "/api/move", body={
        "version": 0, "frame": SLIP_AT, "point": SLIP_POINT, "x": x, "y": y})
    assert status == 200 and json.loads(data) == {"version": 1}
    status, _, data = request(served, "POST", "/api/retrack", body={
        "version": 1, "frame": SLIP_AT, "point": SLIP_POINT, "direction": "forward"})
    assert status == 200 and json.loads(data)["job"]["kind"] == "re-track forward"
    job = _finished(served)
    assert job["state"] == "done" and "re-track ankle forward from frame 24" in job["message"]
    tracks = get_json(served, "/api/tracks")["points"][j]
    err = np.hypot(np.array(tracks["x"][SLIP_AT + 1:]) - seq.points[SLIP_AT + 1:, j, 0],
                   np.array(tracks["y"][SLIP_AT + 1:]) - seq.points[SLIP_AT + 1:, j, 1])
    assert np.median(err) < 1.5
    version = get_json(served, "/api/state")["version"]
    assert request(served, "POST", "/api/save", body={"version": version})[0] == 200
    assert _finished(served)["state"] == "done"
    with open(os.path.join(served.session.run_dir, "points.csv"), newline="") as fh:
        row = [r for r in csv.DictReader(fh) if r["frame"] == str(SLIP_AT)
               and r["point"] == SLIP_POINT][0]
    assert row["status"] == "manual" and float(row["x"]) == x
    assert not get_json(served, "/api/state")["dirty"]


def _finished(server, timeout=60):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        job = get_json(server, "/api/job")["job"]
        if job["state"] != "running":
            return job
        time.sleep(0.05)
    raise AssertionError("the job did not end")


def test_a_stale_tab_gets_409_with_the_current_version(served):
    body = {"version": 0, "frame": 5, "point": "head", "x": 10.0, "y": 10.0}
    assert request(served, "POST", "/api/move", body=body)[0] == 200
    status, _, data = request(served, "POST", "/api/move", body=dict(body, frame=6))
    assert status == 409 and json.loads(data)["version"] == 1
    status, _, data = request(served, "POST", "/api/undo", body={"version": 1})
    assert status == 200 and json.loads(data) == {"version": 2}
    assert request(served, "POST", "/api/redo", body={"version": 2})[0] == 200


# ------------------------------------------------------------------ malformed
@pytest.mark.parametrize("method, path, raw, headers, expected", [
    ("POST", "/api/move", b"{not json", None, 400),
    ("POST", "/api/move", b"[1, 2]", None, 400),
    ("POST", "/api/move", b"\xff\xfe", None, 400),
    ("POST", "/api/move", b'{"version": 0}', None, 400),
    ("POST", "/api/move", b'{"version": 0}', {"Content-Type": "text/plain"}, 415),
    ("POST", "/api/move", b'{"version": 0}', {"Content-Length": None}, 411),
    ("POST", "/api/move", b'{"version": 0}', {"Content-Length": "abc"}, 400),
    ("POST", "/api/move", b'{"version": 0}', {"Content-Length": str(MAX_BODY + 1)}, 413),
    ("POST", "/api/move", b'{"version": 0}', {"Content-Length": "-5"}, 413),
    ("POST", "/api/nothing", b"{}", None, 404),
    ("POST", "/api/state", b"{}", None, 405),
    ("GET", "/api/move", None, None, 404),
    ("PUT", "/api/move", b"{}", None, 405),
    ("DELETE", "/", None, None, 405),
    ("HEAD", "/", None, None, 405),
    ("BREW", "/", None, None, 405),
    ("GET", "/nothing/here", None, None, 404),
])
def test_malformed_requests_are_4xx(served, method, path, raw, headers, expected):
    sent = {"Content-Type": "application/json"} if raw is not None else {}
    sent.update(headers or {})
    status, _, data = request(served, method, path, raw=raw, headers=sent)
    assert status == expected, data
    assert get_json(served, "/api/state")["version"] == 0       # nothing changed


def test_a_broken_request_line_is_400(served):
    import socket
    for line, answer in ((b"GET / HTTP/1.x\r\n\r\n", b"Error code: 400"),
                         (b"GET / HTTP/1.1 extra words\r\n\r\n", b"Error code: 400"),
                         (b"GARBAGE\r\n\r\n", b"Error code: 400")):
        with socket.create_connection(("127.0.0.1", served.port), timeout=10) as s:
            s.sendall(line)
            reply = b""
            while chunk := s.recv(4096):
                reply += chunk
        assert answer in reply, (line, reply[:200])


def test_deeply_nested_json_is_400_not_500(served):
    raw = b"[" * (MAX_BODY - 1)
    status, _, data = request(served, "POST", "/api/move", raw=raw,
                              headers={"Content-Type": "application/json"})
    assert status == 400 and b"nested too deeply" in data, data[:200]
    assert get_json(served, "/api/state")["version"] == 0


def test_a_body_shorter_than_its_content_length_frees_the_thread(served, monkeypatch):
    import socket
    import time
    from fantrack.review import server as server_module
    monkeypatch.setattr(server_module._Handler, "timeout", 1.0)
    head = (f"POST /api/move HTTP/1.1\r\nHost: 127.0.0.1:{served.port}\r\n"
            f"X-Fantrack-Token: {served.token}\r\nContent-Type: application/json\r\n"
            f"Content-Length: 100\r\n\r\n").encode()
    with socket.create_connection(("127.0.0.1", served.port), timeout=10) as s:
        start = time.monotonic()
        s.sendall(head + b'{"version":')              # 11 of the 100 bytes, then silence
        reply = b""
        while chunk := s.recv(4096):                   # the server closes the connection
            reply += chunk
        waited = time.monotonic() - start
    assert reply.startswith(b"HTTP/1.1 408") and b"did not arrive" in reply, reply[:300]
    assert waited < 8.0
    assert get_json(served, "/api/state")["version"] == 0


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=False)
    | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner,
                                                               max_size=3), max_leaves=6)
fields = st.fixed_dictionaries({}, optional={
    "version": json_values | st.just(0), "frame": json_values | st.integers(-2, 50),
    "point": json_values | st.sampled_from(["head", "ankle", 3]), "x": json_values,
    "y": json_values, "direction": json_values | st.just("backward"),
    "limit": json_values | st.integers(-1, 5), "points": json_values})


@settings(max_examples=150, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(action=st.sampled_from(["move", "remove", "undo", "redo", "retrack", "save", "cancel",
                               "start"]), body=fields)
def test_any_body_to_any_action_is_answered_never_500(served, action, body):
    status, _, data = request(served, "POST", f"/api/{action}", body=body)
    assert status in (200, 400, 409), (status, data)
    reply = json.loads(data)
    assert ("error" in reply) == (status != 200)
    job = served.session.job
    if job is not None:
        served.session.wait(60)
        assert job.state != "failed" or "failed" in job.message


# ------------------------------------------------------------------ the command
def test_fantrack_review_serves_until_ctrl_c(made_run, tmp_path):
    run = str(tmp_path / "run")
    shutil.copytree(made_run[0], run)
    # Ctrl-C as a terminal sends it: with SIGINT handled, even where this test
    # runs with SIGINT ignored (a job started in the background, as CI may be),
    # which a child would inherit, and Python then leaves ignored.
    as_from_a_terminal = ("import runpy, signal, sys; "
                          "signal.signal(signal.SIGINT, signal.default_int_handler); "
                          "sys.argv = ['fantrack'] + sys.argv[1:]; "
                          "runpy.run_module('fantrack', run_name='__main__', alter_sys=True)")
    proc = subprocess.Popen([sys.executable, "-c", as_from_a_terminal, "review", run,
                             "--no-browser"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = [proc.stdout.readline() for _ in range(2)]
        url = lines[1].split("open ", 1)[1].strip()
        port, token = int(url.split(":")[2].split("/")[0]), url.split("token=")[1]
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
        conn.request("POST", "/api/move", json.dumps(
            {"version": 0, "frame": 9, "point": "hip", "x": 40.0, "y": 50.0}),
            {"X-Fantrack-Token": token, "Content-Type": "application/json"})
        assert conn.getresponse().status == 200
        conn.close()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert "unsaved changes" in err and ".review-autosave.npz" in err
    assert os.path.isfile(os.path.join(run, ".review-autosave.npz"))


def test_fantrack_review_refuses_what_it_cannot_open(tmp_path, made_run, capsys):
    from fantrack.cli import main
    assert main(["review", str(tmp_path / "nothing.mp4"), "--out", str(tmp_path / "o"),
                 "--no-browser"]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["review", str(tmp_path / "x.mp4"), "--video", "v.mp4", "--no-browser"]) == 2
    assert "--video is for a run folder" in capsys.readouterr().err
    assert main(["review", str(tmp_path / "x.mp4"), "--out", made_run[0], "--no-browser"]) == 2
    assert "holds a run already" in capsys.readouterr().err
    assert main(["review", made_run[0], "--port", "70000", "--no-browser"]) == 2
    assert "port=70000" in capsys.readouterr().err
