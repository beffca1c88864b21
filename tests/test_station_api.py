"""The operator station's JSON API over HTTP: runs, stream, result, abort and one-line errors."""

from __future__ import annotations

import json
import time

import httpx
import pytest
from station_server import serving


@pytest.fixture(scope="module")
def server():
    with serving() as (url, station), httpx.Client(base_url=url, timeout=60) as client:
        yield client, station


def wait_done(client, run_id, timeout=120.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        state = client.get(f"/api/runs/{run_id}").json()
        if state["done"]:
            return state
        time.sleep(0.05)
    raise AssertionError(f"run {run_id} did not end")


def test_page_and_index(server):
    """The page, its script and the API index are served; unknown paths are JSON 404s."""
    client, _ = server
    page = client.get("/")
    assert page.status_code == 200 and 'id="camera-1"' in page.text
    assert client.get("/static/station.js").status_code == 200
    assert "POST /api/runs" in client.get("/api").json()["endpoints"]
    assert client.get("/api/health").json()["ok"] is True
    missing = client.get("/nope")
    assert missing.status_code == 404 and missing.json() == {
        "error": "no such page or endpoint: /nope"}
    assert client.get("/api/runs/none").status_code == 404


def test_options_and_preview(server):
    """Options list the worlds and controllers; a preview returns both cameras' frames."""
    client, _ = server
    options = client.get("/api/options").json()
    assert set(options["controllers"]) == {"qp4", "qp3", "pid3", "pid4", "qp4-c", "qp3-c",
                                           "pid3-c", "pid4-c"}
    frames = client.post("/api/preview", json={"world": "paper"}).json()["frames"]
    assert [f["camera"] for f in frames] == [1, 2] and frames[0]["width"] == 640


@pytest.mark.parametrize("body, status, text", [
    ({"world": "manual", "dx_um": 5000}, 400, "beyond the ±3 mm stroke"),
    ({"world": "manual", "dx_um": "abc"}, 400, "dx_um must be a real number"),
    ({"controller": "lqr"}, 400, "controller must be one of"),
    ({"speed": -1}, 400, "speed must be in"),
    ({"seed": 1.5}, 400, "seed must be an integer"),
    ("not json", 400, "must be a JSON object"),
])
def test_bad_input_is_a_4xx_with_one_line(server, body, status, text):
    """Bad parameters give a 4xx JSON error of one line, and the server keeps serving."""
    client, _ = server
    if isinstance(body, str):
        response = client.post("/api/runs", content=body)
    else:
        response = client.post("/api/runs", json=body)
    assert response.status_code == status
    message = response.json()["error"]
    assert text in message and "\n" not in message and "Traceback" not in message
    assert client.get("/api/health").status_code == 200


def test_run_stream_result_and_second_start(server):
    """A run streams server-sent events, refuses a second start (409) and ends with the CLI JSON."""
    client, _ = server
    created = client.post("/api/runs", json={"world": "paper", "controller": "qp4",
                                             "speed": 4})
    assert created.status_code == 201
    run = created.json()
    busy = client.post("/api/runs", json={})
    assert busy.status_code == 409 and run["id"] in busy.json()["error"]
    assert client.get(run["links"]["result"]).status_code == 409  # not ready yet
    events, updates = [], 0
    with client.stream("GET", run["links"]["events"]) as stream:
        event = None
        for line in stream.iter_lines():
            if line.startswith("event: "):
                event = line[7:]
            elif line.startswith("data: "):
                data = json.loads(line[6:])
                events.append((event, data))
                updates += event == "update"
                if event == "end":
                    break
    assert events[-1] == ("end", {"status": "aligned"}) and updates >= 5
    frames = [f for _, d in events for f in d.get("frames", [])]
    assert {f["kind"] for f in frames} == {"look", "live"}
    assert any(f["detection"] and f["detection"]["ok"] for f in frames)
    result = client.get(run["links"]["result"]).json()
    assert result["controller"] == "qp4" and result["metrics"]["success"] is True
    assert set(result) == {"scenario", "controller", "metrics"}  # as visalign align --json
    samples = client.get(f"/api/runs/{run['id']}/samples", params={"since": 10}).json()
    assert samples["start"] == 10 and len(samples["t"]) == len(samples["internal"]) > 100
    assert client.get(f"/api/runs/{run['id']}/frames/1.jpg").headers["content-type"] \
        == "image/jpeg"
    assert client.get(f"/api/runs/{run['id']}/samples", params={"lane": 3}).status_code == 400
    listed = client.get("/api/runs").json()["runs"]
    assert run["id"] in [r["id"] for r in listed]


def test_abort_over_the_api(server):
    """POST .../abort ends a run "aborted" with the stage at rest within 50 ms (true state)."""
    client, _ = server
    run = client.post("/api/runs", json={"controller": "pid3", "speed": 1}).json()
    deadline = time.monotonic() + 60
    while client.get(f"/api/runs/{run['id']}").json()["lanes"][0]["phase"] != "move 1":
        assert time.monotonic() < deadline
        time.sleep(0.01)
    assert client.post(run["links"]["abort"]).status_code == 202
    state = wait_done(client, run["id"])
    assert state["status"] == "aborted"
    stop = state["lanes"][0]["stop"]
    assert stop["true_state"] and stop["stop_time_s"] <= 0.05
    assert client.get(run["links"]["result"]).json()["metrics"]["success"] is False


def test_check_says_what_is_wrong_without_failing(server):
    """POST /api/check answers 200 with ok and the one-line error, and starts nothing."""
    client, station = server
    before = len(station.runs)
    bad = client.post("/api/check", json={"world": "manual", "dx_um": 5000})
    assert bad.status_code == 200 and bad.json()["ok"] is False
    assert "stroke" in bad.json()["error"]
    good = client.post("/api/check", json={"controller": "pid3"}).json()
    assert good["ok"] and good["request"]["controller"] == "pid3"
    assert len(station.runs) == before
