"""The questionnaire web app (apps/questionnaire): whole browser sessions in Debian's Chromium
driven by Playwright (a session to its code, a clip that fails to load, the link reopened in new
tabs), 50 participants at once on loopback, and a hostile client: every bad input refused with
nothing stored, bodies over the limit (chunked too) refused while read, answers before a clip
could have ended refused, registrations limited, exports safe in spreadsheets, start-up
failures told in one line. Each test starts its own server (a child process) on its own SQLite
file, or shares the module's ``live`` one.

Needs the front end (``npm ci`` in apps/questionnaire) and Debian's chromium: ``make web-env``
installs both (chromium with apt-get when run as root)."""

from __future__ import annotations

import csv
import datetime as dt
import http.client
import io
import re
import shutil
import socket
import sqlite3
import statistics
import subprocess
import sys
import threading
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pandas as pd
import pytest

from dreyeve import paths
from dreyeve.foveation import stimuli as st
from dreyeve.perception.simulate import SERVER_SCRIPT, QuestionnaireServer

TOKEN = "test-admin-token"
CHROMIUM = "chromium"
APP = paths.REPO_ROOT / "apps" / "questionnaire"
NODE_MODULES = APP / "node_modules"
FRAMES = 8  # frames per demo clip: 0.32 s at 25 fps
VIDEO = "#jspsych-video-button-response-stimulus"
BUTTON = "#jspsych-video-button-response-btngroup button"


def browser_problem(node_modules: Path = NODE_MODULES, chromium: str | None = None) -> str:
    """Why the browser tests cannot run, in one line naming ``make web-env`` ('' when they
    can)."""
    if not (node_modules / "jspsych" / "dist").is_dir():
        return (f"{node_modules}: the questionnaire's front end is not installed; run "
                f"`make web-env` (npm ci in apps/questionnaire)")
    if chromium is None:
        return ("Debian's chromium is missing: run `make web-env` (as root it runs apt-get "
                "install chromium)")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright is not installed: run `make env`, then `make web-env`"
    return ""


def _require_front_end() -> None:
    problem = browser_problem(chromium="not needed")
    if problem:
        pytest.fail(problem, pytrace=False)


@pytest.fixture(scope="module")
def browser():
    """One headless Chromium for the module's browser tests (each opens its own context)."""
    executable = shutil.which(CHROMIUM)
    problem = browser_problem(chromium=executable)
    if problem:
        pytest.fail(problem, pytrace=False)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        chromium = pw.chromium.launch(executable_path=executable, headless=True,
                                      args=["--no-sandbox",
                                            "--autoplay-policy=no-user-gesture-required"])
        try:
            yield chromium
        finally:
            chromium.close()


@pytest.fixture(scope="module")
def stimulus_folder(tmp_path_factory) -> Path:
    """24 demo clips (four per source and acting half), 8 frames (0.32 s) each."""
    return st.demo_stimuli(tmp_path_factory.mktemp("stimuli"), clips=24, frames=FRAMES).folder


def _server(folder: Path, db: Path, **kw) -> QuestionnaireServer:
    _require_front_end()
    return QuestionnaireServer(folder, f"sqlite:///{db}", admin_token=kw.pop("admin_token", TOKEN),
                               **kw)


def _rows(db: Path, sql: str) -> list[tuple]:
    with sqlite3.connect(db) as con:
        return con.execute(sql).fetchall()


def _counts(db: Path) -> dict[str, int]:
    return {t: _rows(db, f"SELECT COUNT(*) FROM {t}")[0][0]
            for t in ("participants", "assignments", "answers")}


def _copy_stimuli(folder: Path, to: Path, edit=None) -> Path:
    """A copy of a stimulus folder whose manifest ``edit(table)`` may change."""
    shutil.copytree(folder, to)
    if edit is not None:
        table = pd.read_csv(to / st.MANIFEST_FILE, dtype={"clip_id": str})
        edit(table, to)
        table.to_csv(to / st.MANIFEST_FILE, index=False)
    return to


def _watch(client: httpx.Client, pid: str, clip: dict) -> None:
    """Play a clip as the page does: start, its duration, end; the server counts it watched."""
    event = {"participant_id": pid, "trial": clip["trial"], "clip_id": clip["clip_id"]}
    assert client.post("/api/plays", json={**event, "event": "start"}).status_code == 200
    time.sleep(clip["duration_s"])
    r = client.post("/api/plays", json={**event, "event": "end"})
    assert r.status_code == 200 and r.json()["watched"] is True, r.text


def _complete(client: httpx.Client, safety: int = 3) -> tuple[str, list[dict], str]:
    """Register, watch and answer every clip, complete; (participant id, clips, code)."""
    r = client.post("/api/participants", json={"consent": True})
    assert r.status_code == 201, r.text
    pid, clips = r.json()["participant_id"], r.json()["clips"]
    for clip in clips:
        _watch(client, pid, clip)
        r = client.post("/api/answers", json={"participant_id": pid, "trial": clip["trial"],
                                              "clip_id": clip["clip_id"], "safety": safety,
                                              "human": False})
        assert r.status_code == 201, r.text
    r = client.post(f"/api/participants/{pid}/complete")
    assert r.status_code == 200, r.text
    return pid, clips, r.json()["completion_code"]


# --------------------------------------------------------------------------------------------
# the browser


def _wait_until(page, expression: str, timeout: float = 20_000) -> None:
    """Poll a JavaScript expression until it is true (``page.wait_for_function`` evaluates
    its predicate with ``eval``, which the server's CSP forbids)."""
    deadline = time.monotonic() + timeout / 1000
    while not page.evaluate(expression):
        assert time.monotonic() < deadline, f"still false after {timeout} ms: {expression}"
        time.sleep(0.05)


def _column(page) -> tuple[float, float]:
    """Left edge and width (CSS px) of the page's layout column."""
    box = page.locator(".jspsych-content").first.bounding_box()
    return round(box["x"]), round(box["width"])


@pytest.mark.slow
def test_browser_session_from_consent_to_completion_code(browser, stimulus_folder, tmp_path):
    """Declining consent stores nothing; then a whole session, each clip played to its end,
    ends with a completion code, and the database holds exactly the answers clicked and a
    whole play of every clip. Every page shares one layout column, the clips scale up to the
    window and stay on screen, and the page breaks no rule of the server's CSP."""
    db = tmp_path / "browser.sqlite"
    chosen = []
    with _server(stimulus_folder, db, seed=1) as server:
        declined = browser.new_page()
        declined.goto(server.base_url + "/")
        declined.get_by_role("button", name="I do not agree").click()
        declined.wait_for_selector("#no-consent")
        assert _counts(db) == {"participants": 0, "assignments": 0, "answers": 0}
        declined.close()
        context = browser.new_context(viewport={"width": 1280, "height": 720})
        page = context.new_page()
        errors = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        page.on("console", lambda msg: errors.append(msg.text) if msg.type == "error" else None)
        page.goto(server.base_url + "/")
        columns = {"consent": _column(page)}
        page.get_by_role("button", name="I agree").click()
        page.get_by_role("button", name="Start").wait_for()
        columns["start"] = _column(page)
        page.get_by_role("button", name="Start").click()
        for trial in range(5):
            page.wait_for_selector(VIDEO)
            # the button stays disabled until the clip has played to its end (both read in
            # one evaluation: on a loaded machine a short clip may already have ended)
            disabled, ended = page.evaluate(
                f"[document.querySelector('{BUTTON}') === null || "
                f"document.querySelector('{BUTTON}').disabled, "
                f"document.querySelector('{VIDEO}').ended]")
            assert disabled or ended
            _wait_until(page,
                f"document.querySelector('{BUTTON}') && "
                f"!document.querySelector('{BUTTON}').disabled", timeout=20_000)
            width, ended = page.evaluate(
                f"[document.querySelector('{VIDEO}').videoWidth, "
                f"document.querySelector('{VIDEO}').ended]")
            assert width == 160 and ended  # Chromium decoded and played the WebM
            if trial == 0:
                columns["video"] = _column(page)
                video = page.locator(VIDEO).bounding_box()
                button = page.locator(BUTTON).bounding_box()
                # scaled up from 160 px to the column, the button still on screen
                assert video["width"] >= 4 * 160 and video["x"] >= 0, video
                assert video["x"] + video["width"] <= 1280, video
                assert button["y"] + button["height"] <= 720, (video, button)
            page.locator(BUTTON).click()
            if trial == 0:
                page.wait_for_selector("#jspsych-survey-multi-choice-next")
                columns["questions"] = _column(page)
            safety, human = 1 + (trial + 2) % 5, trial % 2 == 0
            page.check(f"#jspsych-survey-multi-choice-response-0-{safety - 1}")
            page.check(f"#jspsych-survey-multi-choice-response-1-{0 if human else 1}")
            page.click("#jspsych-survey-multi-choice-next")
            chosen.append((trial, safety, human))
        code = page.wait_for_selector("#completion-code", timeout=20_000).inner_text()
        columns["code"] = _column(page)
        # a reload shows the same code and stores nothing more
        page.reload()
        assert page.wait_for_selector("#completion-code").inner_text() == code
        columns["code after a reload"] = _column(page)
        assert not errors, errors  # a CSP violation is logged as a console error
        context.close()
    assert len(set(columns.values())) == 1, columns
    people = _rows(db, "SELECT id, completion_code FROM participants")
    assert people == [(1, code)] and code.startswith("DRV-")
    answers = _rows(db, "SELECT trial, safety, human FROM answers WHERE participant = 1 "
                        "ORDER BY trial")
    assert answers == [(t, s, int(h)) for t, s, h in chosen]
    assigned = _rows(db, "SELECT a.trial, a.clip_id FROM assignments a JOIN answers b "
                         "ON a.participant = b.participant AND a.trial = b.trial "
                         "AND a.clip_id = b.clip_id")
    assert len(assigned) == 5
    views = _rows(db, "SELECT trial, ended_s - started_s FROM views ORDER BY trial")
    assert [t for t, _ in views] == [0, 1, 2, 3, 4]
    assert all(s >= 0.9 * FRAMES / 25 - 0.05 for _, s in views), views


@pytest.mark.slow
def test_a_clip_that_fails_to_load_is_told_reported_and_skipped(browser, stimulus_folder,
                                                                tmp_path):
    """A clip missing on the server (404) and one that cannot be decoded: the page says so,
    the participant continues, the server logs both, and the code counts them as done."""
    folder = _copy_stimuli(stimulus_folder, tmp_path / "stimuli")
    db = tmp_path / "broken.sqlite"
    with _server(folder, db, seed=2, extra_args=["--clips-per-participant", "3"]) as server:
        context = browser.new_context()
        page = context.new_page()
        page.goto(server.base_url + "/")
        page.get_by_role("button", name="I agree").click()
        page.get_by_role("button", name="Start").wait_for()
        clips = dict(_rows(db, "SELECT trial, clip_id FROM assignments WHERE participant = 1"))
        (folder / f"{clips[0]}.webm").unlink()  # 404
        (folder / f"{clips[1]}.webm").write_bytes(b"\x1a\x45\xdf\xa3" + b"\x00garbage" * 500)
        page.get_by_role("button", name="Start").click()
        for trial in (0, 1):
            note = page.wait_for_selector("#clip-error", timeout=20_000)
            assert f"Video {trial + 1} of 3 could not be played" in " ".join(
                note.inner_text().split())
            _wait_until(page, f"!document.querySelector('{BUTTON}').disabled")
            page.locator(BUTTON).click()
        _wait_until(page, f"document.querySelector('{VIDEO}') && "
                               f"document.querySelector('{VIDEO}').ended", timeout=20_000)
        page.locator(BUTTON).click()
        page.check("#jspsych-survey-multi-choice-response-0-2")
        page.check("#jspsych-survey-multi-choice-response-1-0")
        page.click("#jspsych-survey-multi-choice-next")
        code = page.wait_for_selector("#completion-code", timeout=20_000).inner_text()
        context.close()
        log = "\n".join(server.log)
    assert code.startswith("DRV-")
    assert _rows(db, "SELECT trial FROM answers") == [(2,)]
    assert _rows(db, "SELECT trial FROM plays WHERE kind = 'error' ORDER BY trial") == [(0,), (1,)]
    for trial in (0, 1):
        assert f"clip {clips[trial]} failed to load for participant 1 (trial {trial})" in log, log


@pytest.mark.slow
def test_reopening_the_link_in_new_tabs_keeps_one_participant(browser, live):
    """Two tabs of one browser both at the consent, both agree; a third tab opened later: one
    participant, and the third tab resumes without asking again. On a phone-sized window the
    clip fits the screen."""
    server, db = live.server, live.db
    before = _counts(db)["participants"]
    context = browser.new_context(viewport={"width": 390, "height": 700})
    first, second = context.new_page(), context.new_page()
    for page in (first, second):
        page.goto(server.base_url + "/")
        page.get_by_role("button", name="I agree").wait_for()
    first.get_by_role("button", name="I agree").click()
    first.get_by_role("button", name="Start").wait_for()
    second.get_by_role("button", name="I agree").click()
    second.get_by_role("button", name="Start").wait_for()
    third = context.new_page()
    third.goto(server.base_url + "/")
    third.get_by_role("button", name="Start").wait_for()
    assert third.get_by_role("button", name="I agree").count() == 0
    assert _counts(db)["participants"] == before + 1
    third.get_by_role("button", name="Start").click()
    _wait_until(third, f"document.querySelector('{VIDEO}') && "
                       f"document.querySelector('{VIDEO}').videoWidth > 0")
    video = third.locator(VIDEO).bounding_box()
    assert video["x"] >= 0 and video["x"] + video["width"] <= 390, video
    context.close()


def test_the_browser_tests_name_make_web_env_when_something_is_missing(tmp_path):
    for problem in (browser_problem(node_modules=tmp_path / "none", chromium="/usr/bin/x"),
                    browser_problem(chromium=None)):
        assert "make web-env" in problem and "\n" not in problem, problem


# --------------------------------------------------------------------------------------------
# load


N_PARTICIPANTS = 50
LOAD_LIMIT_S = 90.0  # each participant plays five 0.32 s clips and sends 16 requests


@pytest.mark.slow
def test_fifty_participants_at_once(stimulus_folder, tmp_path):
    db = tmp_path / "load.sqlite"
    manifest = st.read_manifest(stimulus_folder).set_index("clip_id")
    start = threading.Barrier(N_PARTICIPANTS)

    def participant(i: int) -> dict:
        with httpx.Client(base_url=server.base_url, timeout=30) as client:
            start.wait(timeout=30)
            r = client.post("/api/participants", json={"consent": True})
            assert r.status_code == 201, r.text
            body = r.json()
            sent = []
            for clip in body["clips"]:
                _watch(client, body["participant_id"], clip)
                answer = {"participant_id": body["participant_id"], "trial": clip["trial"],
                          "clip_id": clip["clip_id"], "safety": 1 + (i + clip["trial"]) % 5,
                          "human": (i * 7 + clip["trial"]) % 3 == 0}
                r = client.post("/api/answers", json=answer)
                assert r.status_code == 201, r.text
                if (i + clip["trial"]) % 4 == 0:  # a replayed request
                    again = client.post("/api/answers", json=answer)
                    assert again.status_code == 200 and again.json()["stored"] is False
                sent.append(answer)
            r = client.post(f"/api/participants/{body['participant_id']}/complete")
            assert r.status_code == 200, r.text
            return {"id": body["participant_id"], "code": r.json()["completion_code"],
                    "answers": sent}

    with _server(stimulus_folder, db) as server:
        t0 = time.monotonic()
        with ThreadPoolExecutor(max_workers=N_PARTICIPANTS) as pool:
            results = list(pool.map(participant, range(N_PARTICIPANTS)))
        elapsed = time.monotonic() - t0
    assert elapsed < LOAD_LIMIT_S, f"50 participants took {elapsed:.1f} s"
    assert _counts(db) == {"participants": 50, "assignments": 250, "answers": 250}
    stored = {(pid, trial): (clip, safety, bool(human)) for pid, trial, clip, safety, human in
              _rows(db, "SELECT p.public_id, a.trial, a.clip_id, a.safety, a.human FROM "
                        "answers a JOIN participants p ON p.id = a.participant")}
    sent = {(r["id"], a["trial"]): (a["clip_id"], a["safety"], a["human"])
            for r in results for a in r["answers"]}
    assert stored == sent  # every answer stored exactly once, as sent
    codes = dict(_rows(db, "SELECT public_id, completion_code FROM participants"))
    assert codes == {r["id"]: r["code"] for r in results} and len(set(codes.values())) == 50
    # the server's assignments stay balanced: sources, acting halves within each, clips
    assigned = Counter(c for (c,) in _rows(db, "SELECT clip_id FROM assignments"))
    per_clip = manifest.assign(n=[assigned.get(c, 0) for c in manifest.index])
    sources = per_clip.groupby("source")["n"].sum()
    assert len(sources) == 3 and sources.max() - sources.min() <= 1, sources.to_dict()
    for _, part in per_clip.groupby("source"):
        halves = part.groupby("acting")["n"].sum()
        assert halves.max() - halves.min() <= 1, halves.to_dict()
        for _, cell in part.groupby("acting"):
            assert cell["n"].max() - cell["n"].min() <= 1, cell["n"].to_dict()
    for r in results:  # five different clips each
        assert len({a["clip_id"] for a in r["answers"]}) == 5


#: Keep-alive requests timed on one connection; their median must stay well under Linux's
#: 40 ms delayed ACK, which a server without TCP_NODELAY waits for on every response.
KEEP_ALIVE_REQUESTS = 40
KEEP_ALIVE_MEDIAN_MS = 20.0


def keep_alive_latency_ms(base_url: str, n: int = KEEP_ALIVE_REQUESTS) -> dict[str, float]:
    """Median milliseconds of ``n`` GET and ``n`` POST requests on one keep-alive connection."""
    where = urlsplit(base_url)
    con = http.client.HTTPConnection(where.hostname, where.port, timeout=10)
    out = {}
    try:
        for method, path, body in (("GET", "/api/config", None),
                                   ("POST", "/api/participants", b'{"consent": "no"}')):
            times = []
            for _ in range(n):
                t0 = time.perf_counter()
                con.request(method, path, body=body,
                            headers={"Content-Type": "application/json"} if body else {})
                con.getresponse().read()
                times.append(1000 * (time.perf_counter() - t0))
            out[f"{method} {path}"] = statistics.median(times)
    finally:
        con.close()
    return out


def test_keep_alive_requests_do_not_wait_for_delayed_acks(live):
    latency = keep_alive_latency_ms(str(live.client.base_url))
    assert max(latency.values()) < KEEP_ALIVE_MEDIAN_MS, latency


# --------------------------------------------------------------------------------------------
# bad input


class Live:
    def __init__(self, server: QuestionnaireServer, client: httpx.Client, db: Path):
        self.server, self.client, self.db = server, client, db

    def __iter__(self):  # client, db = live
        return iter((self.client, self.db))


@pytest.fixture(scope="module")
def live(stimulus_folder, tmp_path_factory):
    """One server for the tests below (each counts what it adds)."""
    (stimulus_folder / "secret.webm").write_bytes(b"not in the manifest")
    db = tmp_path_factory.mktemp("bad") / "bad.sqlite"
    with _server(stimulus_folder, db) as server, httpx.Client(base_url=server.base_url,
                                                               timeout=30) as client:
        yield Live(server, client, db)


@pytest.mark.slow
def test_every_bad_input_is_refused_and_stores_nothing(live):
    client, db = live
    r = client.post("/api/participants", json={"consent": True})
    assert r.status_code == 201
    pid, clips = r.json()["participant_id"], r.json()["clips"]
    good = {"participant_id": pid, "trial": 0, "clip_id": clips[0]["clip_id"], "safety": 4,
            "human": True}
    _watch(client, pid, clips[0])
    _watch(client, pid, clips[1])
    assert client.post("/api/answers", json=good).status_code == 201
    baseline = _counts(db)
    mine = f"(SELECT id FROM participants WHERE public_id = '{pid}')"
    stored = _rows(db, f"SELECT * FROM answers WHERE participant = {mine}")
    assert len(stored) == 1

    second = {**good, "trial": 1, "clip_id": clips[1]["clip_id"]}
    bad_answers = [
        {**second, "safety": 0}, {**second, "safety": 6}, {**second, "safety": 2.5},
        {**second, "safety": "3"}, {**second, "safety": None}, {**second, "safety": True},
        {k: v for k, v in second.items() if k != "safety"},
        {**second, "human": "yes"}, {**second, "human": 1}, {**second, "human": None},
        {k: v for k, v in second.items() if k != "human"},
        {**second, "trial": -1}, {**second, "trial": 5}, {**second, "trial": "1"},
        {**second, "clip_id": clips[2]["clip_id"]},  # not this trial's clip
        {**second, "clip_id": "../manifest"},
        {**second, "participant_id": "nobody-nobody"},
        {**second, "extra": 1},
        {**second, "response_ms": -5},
        {**good, "safety": 2},  # a different answer to an answered trial
        [second], "second",
    ]
    for body in bad_answers:
        r = client.post("/api/answers", json=body)
        assert 400 <= r.status_code < 500, (body, r.status_code, r.text)
        assert r.json()["error"], body
        assert _counts(db) == baseline, body
    for raw in (b"{bad json", b"", b"safety=3", b"x" * 20_000):
        r = client.post("/api/answers", content=raw, headers={"content-type":
                                                                 "application/json"})
        assert 400 <= r.status_code < 500 and r.json()["error"], (raw[:20], r.status_code)
        assert _counts(db) == baseline
    for body in ({"consent": False}, {"consent": "yes"}, {}, {"consent": True, "age": 30},
                 None):
        r = client.post("/api/participants", json=body)
        assert 400 <= r.status_code < 500 and r.json()["error"], body
        assert _counts(db) == baseline, body
    play = {k: second[k] for k in ("participant_id", "trial", "clip_id")}
    for event in ({"event": "paused"}, {"event": "end", "detail": "x" * 301},
                  {"event": "start", "trial": 5}, {"event": "start", "participant_id": "nobody"},
                  {"event": "start", "clip_id": clips[2]["clip_id"]},
                  {"event": "start", "safety": 3}):
        r = client.post("/api/plays", json={**play, **event})
        assert r.status_code in (400, 404, 422) and r.json()["error"], event
    r = client.post(f"/api/participants/{pid}/complete")
    assert r.status_code == 409 and "not answered" in r.json()["error"]
    assert client.post("/api/participants/nobody-nobody/complete").status_code == 404
    assert client.get("/api/participants/nobody-nobody").status_code == 404
    assert _rows(db, f"SELECT * FROM answers WHERE participant = {mine}") == stored
    assert _rows(db, f"SELECT completion_code FROM participants WHERE id = {mine}") == [(None,)]
    # resubmitting the stored answer is accepted and stores nothing new
    r = client.post("/api/answers", json=good)
    assert r.status_code == 200 and r.json()["stored"] is False
    assert _counts(db) == baseline
    # the database refuses an out-of-range score on its own too
    with pytest.raises(sqlite3.IntegrityError), sqlite3.connect(db) as con:
        con.execute(f"INSERT INTO answers VALUES ({mine}, 1, ?, 9, 1, NULL, '2026-01-01')",
                    (clips[1]["clip_id"],))


def _chunked_post(base_url: str, total_bytes: int, chunk_bytes: int = 64 * 1024,
                  limit_s: float = 30.0) -> tuple[bytes, int]:
    """POST a chunked body of up to ``total_bytes`` on loopback, stopping once the server
    answers or closes; (the server's reply, bytes sent)."""
    where = urlsplit(base_url)
    sent = 0
    with socket.create_connection((where.hostname, where.port), timeout=limit_s) as sock:
        sock.sendall(b"POST /api/answers HTTP/1.1\r\nHost: x\r\nContent-Type: application/json"
                     b"\r\nTransfer-Encoding: chunked\r\n\r\n")
        chunk = b"%x\r\n%s\r\n" % (chunk_bytes, b"[" * chunk_bytes)
        deadline = time.monotonic() + limit_s
        sock.setblocking(False)
        reply = b""
        # whole chunks only: a partial send continues the same chunk
        while (sent < total_bytes or sent % len(chunk)) and time.monotonic() < deadline:
            try:
                reply += sock.recv(65536)
                break  # the server answered (or closed) before the body ended
            except BlockingIOError:
                pass
            except OSError:
                break
            try:
                sent += sock.send(chunk[sent % len(chunk):])
            except BlockingIOError:
                time.sleep(0.001)
            except OSError:
                break
        else:
            try:
                sock.sendall(b"0\r\n\r\n")
            except OSError:
                pass
        sock.setblocking(True)
        try:
            while b"\r\n\r\n" not in reply or not reply.rstrip().endswith(b"}"):
                more = sock.recv(65536)
                if not more:
                    break
                reply += more
        except OSError:
            pass
    return reply, sent


def _peak_rss_mb(pid: int) -> float:
    """The peak resident memory (VmHWM) of a process, MB."""
    status = Path(f"/proc/{pid}/status").read_text()
    return int(re.search(r"VmHWM:\s+(\d+) kB", status).group(1)) / 1024


#: The chunked body sent (bounded) and how much the server's peak memory may grow meanwhile.
CHUNKED_BODY_MB = 64
CHUNKED_GROWTH_LIMIT_MB = 16


def test_a_chunked_body_over_the_limit_is_refused_while_it_is_read(live):
    """Without a Content-Length the 16 KB limit holds too: the server answers 413 after the
    first chunks and its peak memory barely moves (reading 64 MB would add at least 64)."""
    before = _peak_rss_mb(live.server.process.pid)
    reply, sent = _chunked_post(str(live.client.base_url), CHUNKED_BODY_MB * 2**20)
    growth = _peak_rss_mb(live.server.process.pid) - before
    assert reply.startswith(b"HTTP/1.1 413"), reply[:200]
    assert b'"error"' in reply
    assert growth < CHUNKED_GROWTH_LIMIT_MB, f"peak memory grew {growth:.0f} MB ({sent} B sent)"
    assert live.client.get("/api/health").status_code == 200


@pytest.mark.slow
def test_answers_before_a_clip_could_have_ended_are_refused(live):
    """A script that answers at once, or sends a play's start and end back to back, or plays
    every clip at the same time, stores nothing and gets no code; playing each clip for its
    duration does."""
    client, db = live
    r = client.post("/api/participants", json={"consent": True})
    pid, clips = r.json()["participant_id"], r.json()["clips"]
    mine = f"(SELECT id FROM participants WHERE public_id = '{pid}')"

    def answer(clip):
        return client.post("/api/answers", json={"participant_id": pid, "trial": clip["trial"],
                                                 "clip_id": clip["clip_id"], "safety": 2,
                                                 "human": True})

    def event(clip, kind):
        return client.post("/api/plays", json={"participant_id": pid, "trial": clip["trial"],
                                               "clip_id": clip["clip_id"], "event": kind})

    for clip in clips:  # as fast as a script can
        assert answer(clip).status_code == 409
        assert event(clip, "start").status_code == 200
        assert event(clip, "end").json()["watched"] is False
        r = answer(clip)
        assert r.status_code == 409 and "played to its end" in r.json()["error"], r.text
    assert client.post(f"/api/participants/{pid}/complete").status_code == 409
    for clip in clips:  # every clip "played" at once
        event(clip, "start")
    time.sleep(max(c["duration_s"] for c in clips))
    watched = [event(clip, "end").json()["watched"] for clip in clips]
    assert watched == [False] * 4 + [True]  # only the clip started last played alone
    assert answer(clips[0]).status_code == 409
    assert _rows(db, f"SELECT COUNT(*) FROM answers WHERE participant = {mine}") == [(0,)]
    for clip in clips[:4]:
        _watch(client, pid, clip)
    for clip in clips:
        assert answer(clip).status_code == 201
    assert client.post(f"/api/participants/{pid}/complete").status_code == 200


@pytest.mark.slow
def test_registrations_are_limited_per_client(stimulus_folder, tmp_path):
    db = tmp_path / "limit.sqlite"
    with _server(stimulus_folder, db, registration_limit="3/600") as server, \
            httpx.Client(base_url=server.base_url, timeout=30) as client:
        codes = [client.post("/api/participants", json={"consent": True}).status_code
                 for _ in range(3)]
        refused = client.post("/api/participants", json={"consent": True})
    assert codes == [201] * 3
    assert refused.status_code == 429 and refused.json()["error"]
    assert 0 < int(refused.headers["retry-after"]) <= 600
    assert _counts(db)["participants"] == 3


def test_clips_only_from_the_stimulus_folder(live):
    client, _ = live
    ok = client.get("/clips/c0000.webm")
    assert ok.status_code == 200 and ok.headers["content-type"] == "video/webm"
    assert ok.content[:4] == b"\x1a\x45\xdf\xa3"  # an EBML (Matroska/WebM) header
    part = client.get("/clips/c0000.webm", headers={"Range": "bytes=0-99"})
    assert part.status_code == 206 and len(part.content) == 100
    for path in ("/clips/secret.webm", "/clips/manifest.csv", "/clips/c9999.webm",
                 "/clips/..%2Fmanifest.csv", "/clips/%2e%2e%2f%2e%2e%2fetc%2fpasswd",
                 "/clips/c0000.webm%00.csv", "/clips/C0000.WEBM", "/clips/",
                 "/static/../manifest.csv", "/vendor/jspsych/../../package.json"):
        r = client.get(path)
        assert r.status_code == 404, (path, r.status_code)
        assert b"not in the manifest" not in r.content


def test_vendor_serves_only_the_files_the_page_loads(live):
    client, _ = live
    page = client.get("/")
    loaded = re.findall(r'(?:src|href)="/vendor/([^"]+)"', page.text)
    assert len(loaded) == 6
    for name in loaded:
        assert client.get(f"/vendor/{name}").status_code == 200, name
    others = sorted(p.relative_to(NODE_MODULES).as_posix() for p in NODE_MODULES.rglob("*")
                    if p.is_file() and p.relative_to(NODE_MODULES).as_posix() not in loaded)
    assert len(others) > 20
    for name in ["jspsych/package.json", "jspsych/dist/index.js",
                 "jspsych/dist/index.browser.min.js.map", *others[::max(1, len(others) // 25)]]:
        r = client.get(f"/vendor/{name}")
        assert r.status_code == 404 and r.json()["error"], name


def test_every_response_carries_a_csp_and_frame_options(live):
    client, _ = live
    for r in (client.get("/"), client.get("/api/config"), client.get("/clips/c0000.webm"),
              client.get("/static/app.js"), client.get("/nowhere"),
              client.post("/api/answers", content=b"x" * 20_000)):
        csp = r.headers.get("content-security-policy", "")
        assert "default-src 'self'" in csp and "frame-ancestors 'none'" in csp, r.url
        assert r.headers.get("x-frame-options") == "DENY", r.url
        assert r.headers.get("x-content-type-options") == "nosniff", r.url


def test_errors_share_one_shape(live):
    client, _ = live
    for r, status in ((client.get("/nowhere"), 404), (client.get("/api/nothing"), 404),
                      (client.delete("/api/answers"), 405), (client.get("/api/answers"), 405),
                      (client.post("/api/answers", content=b"{",
                                   headers={"content-type": "application/json"}), 422),
                      (client.post("/api/participants", content=b"\xff\xfe"), 422),
                      (client.get("/vendor/nothing.js"), 404)):
        assert r.status_code == status, (r.request.url, r.status_code, r.text)
        body = r.json()
        assert list(body) == ["error"] and isinstance(body["error"], str) and body["error"]


@pytest.mark.slow
def test_replays_after_completion_return_what_the_docstring_says(live):
    client, _ = live
    pid, clips, code = _complete(client)
    # a replayed completion: 200 and the same code; a replayed answer: 200, stored once
    again = client.post(f"/api/participants/{pid}/complete")
    assert again.status_code == 200 and again.json() == {"completion_code": code}
    same = {"participant_id": pid, "trial": 0, "clip_id": clips[0]["clip_id"], "safety": 3,
            "human": False}
    r = client.post("/api/answers", json=same)
    assert r.status_code == 200 and r.json() == {"stored": False, "trial": 0}, r.text
    assert client.post("/api/answers", json={**same, "safety": 4}).status_code == 409


@pytest.mark.slow
def test_admin_page_and_export_behind_the_token(live):
    client, db = live
    pid, clips, code = _complete(client)
    assert client.post(f"/api/participants/{pid}/complete").json()["completion_code"] == code
    for path in ("/admin", "/admin/export.csv"):
        assert client.get(path).status_code == 401
        assert client.get(path, params={"token": "wrong"}).status_code == 403
        assert client.get(path, headers={"Authorization": "Bearer wrong"}).status_code == 403
    page = client.get("/admin", params={"token": TOKEN})
    n = _counts(db)["participants"]
    done = _rows(db, "SELECT COUNT(*) FROM participants WHERE completion_code IS NOT NULL")[0][0]
    assert page.status_code == 200 and f"{n} participants, {done} completed" in page.text
    export = client.get("/admin/export.csv", headers={"Authorization": f"Bearer {TOKEN}"})
    assert export.status_code == 200
    from dreyeve.perception.analysis import read_export

    table = read_export(io.StringIO(export.text), name="export")
    assert len(table) == _counts(db)["answers"]
    mine = table[table["participant_id"] == pid]
    assert list(mine["trial"]) == [0, 1, 2, 3, 4] and (mine["safety"] == 3).all()
    assert not mine["human"].any() and mine["completed"].astype(str).eq("True").all()
    assert list(mine["clip_id"]) == [c["clip_id"] for c in clips]
    for stamp in table["answered_at"]:  # ISO 8601 with its UTC offset
        moment = dt.datetime.fromisoformat(stamp)
        assert moment.utcoffset() == dt.timedelta(0), stamp


@pytest.mark.slow
def test_admin_links_work_for_tokens_with_url_special_characters(stimulus_folder, tmp_path):
    token = "a+b&c=d e/#?%25;'<"
    with _server(stimulus_folder, tmp_path / "token.sqlite", admin_token=token) as server, \
            httpx.Client(base_url=server.base_url, timeout=30) as client:
        page = client.get("/admin", headers={"Authorization": f"Bearer {token}"})
        assert page.status_code == 200
        link = re.search(r"href='([^']+)'", page.text).group(1).replace("&amp;", "&")
        assert client.get(link).status_code == 200, link
        printed = next(line for line in server.log if line.startswith("listening on "))
        admin_url = re.search(r"admin: (\S+)\)", printed).group(1)
        assert httpx.get(admin_url, timeout=30).status_code == 200, admin_url


@pytest.mark.slow
def test_export_cells_cannot_run_as_formulas(stimulus_folder, tmp_path):
    """Manifest fields and ids that begin with = + - @ come out of the export with a leading
    apostrophe, so a spreadsheet shows them as text; participant ids never begin with one."""
    def hostile(table, folder):
        for clip_id in table["clip_id"]:
            (folder / f"{clip_id}.webm").rename(folder / f"-{clip_id}.webm")
        table["clip_id"] = "-" + table["clip_id"]
        table["file"] = table["clip_id"] + ".webm"
        table["landscape"] = '=HYPERLINK("http://example.invalid","x")'
        table["time_of_day"] = "+1+1"
        table["weather"] = "@SUM(A1)"

    folder = _copy_stimuli(stimulus_folder, tmp_path / "stimuli", hostile)
    with _server(folder, tmp_path / "formula.sqlite") as server, \
            httpx.Client(base_url=server.base_url, timeout=30) as client:
        _complete(client)
        ids = [client.post("/api/participants", json={"consent": True}).json()["participant_id"]
               for _ in range(40)]
        text = client.get("/admin/export.csv", params={"token": TOKEN}).text
    rows = list(csv.DictReader(io.StringIO(text)))
    assert len(rows) == 5
    for row in rows:
        for column in ("clip_id", "landscape", "time_of_day", "weather"):
            assert row[column].startswith("'") and row[column][1] in "=+-@", (column, row)
        assert row["participant_id"][0].isalnum()
    assert all(pid[0].isalnum() for pid in ids)


# --------------------------------------------------------------------------------------------
# start-up


def _start(args: list[str], limit_s: float = 60.0) -> tuple[int | None, list[str]]:
    """Start the server with ``args``; (its exit status, or None if it started listening; the
    lines it printed)."""
    process = subprocess.Popen([sys.executable, str(paths.REPO_ROOT / SERVER_SCRIPT), *args],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    try:
        deadline = time.monotonic() + limit_s
        for line in process.stdout:
            lines.append(line.rstrip("\n"))
            if line.startswith("listening on ") or time.monotonic() > deadline:
                return None, lines
        return process.wait(timeout=limit_s), lines
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def _bad_manifest(stimulus_folder: Path, to: Path, column: str, line: int, value) -> Path:
    def edit(table, folder):
        table[column] = table[column].astype(object)
        table.loc[line - 2, column] = value
        if column == "clip_id":
            (folder / table.loc[line - 2, "file"]).rename(folder / f"{value}.webm")
            table.loc[line - 2, "file"] = f"{value}.webm"

    return _copy_stimuli(stimulus_folder, to, edit)


def _fails_in_one_line(args: list[str], *fragments: str) -> None:
    status, lines = _start(args)
    shown = [line for line in lines if line.strip()]
    assert status not in (None, 0), lines
    assert len(shown) == 1 and shown[0].startswith("questionnaire: "), lines
    for fragment in fragments:
        assert fragment in shown[0], (fragment, shown[0])


def _all_fail_in_one_line(cases: list[tuple[list[str], tuple[str, ...]]]) -> None:
    with ThreadPoolExecutor(max_workers=3) as pool:
        list(pool.map(lambda case: _fails_in_one_line(case[0], *case[1]), cases))


@pytest.mark.slow
def test_manifest_clip_ids_the_questionnaire_cannot_serve_stop_the_start(stimulus_folder,
                                                                         tmp_path):
    cases = []
    for k, bad in enumerate(("c 0003", "c0003.x")):
        folder = _bad_manifest(stimulus_folder, tmp_path / f"s{k}", "clip_id", 5, bad)
        cases.append((["--stimuli", str(folder), "--database-url",
                       f"sqlite:///{tmp_path / f'{k}.sqlite'}", "--port", "0"],
                      ("manifest.csv: line 5", repr(bad))))
    _all_fail_in_one_line(cases)


@pytest.mark.slow
def test_start_up_failures_print_one_line_naming_the_cause(stimulus_folder, tmp_path):
    _require_front_end()
    ok = ["--stimuli", str(stimulus_folder), "--admin-token", TOKEN]
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"this is not a database " * 100)
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    empty = _bad_manifest(stimulus_folder, tmp_path / "empty", "kept_resolution", 3, "")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = str(taken.getsockname()[1])
        cases = [
            (["--port", port, "--database-url", f"sqlite:///{tmp_path / 'p.sqlite'}"],
             (f"127.0.0.1:{port}", "in use")),
            (["--port", "0", "--database-url", "not a url"], ("--database-url", "not a url")),
            (["--port", "0", "--database-url", "nosuchdb://x/y"], ("--database-url",)),
            (["--port", "0", "--database-url", f"sqlite:///{junk}"],
             (str(junk), "not a database")),
            (["--port", "0", "--database-url", f"sqlite:///{a_file}/db.sqlite"],
             (str(a_file), "cannot create")),
        ]
        cases = [([*ok, *args], fragments) for args, fragments in cases]
        cases.append((["--stimuli", str(empty), "--port", "0", "--database-url",
                       f"sqlite:///{tmp_path / 'e.sqlite'}"], ("line 3", "kept_resolution")))
        _all_fail_in_one_line(cases)


def test_a_reported_load_failure_is_logged_on_one_line(live):
    client, db = live
    r = client.post("/api/participants", json={"consent": True})
    pid, clip = r.json()["participant_id"], r.json()["clips"][0]
    detail = "MediaError 4\nlistening on http://evil.invalid/"
    r = client.post("/api/plays", json={"participant_id": pid, "trial": 0,
                                        "clip_id": clip["clip_id"], "event": "error",
                                        "detail": detail})
    assert r.status_code == 200
    state = client.get(f"/api/participants/{pid}").json()
    assert state["failed"] == [0] and state["answered"] == []
    deadline = time.monotonic() + 10
    while not any(clip["clip_id"] in line and "failed to load" in line
                  for line in live.server.log):
        assert time.monotonic() < deadline, live.server.log[-5:]
        time.sleep(0.05)
    assert not any(line.startswith("listening on http://evil") for line in live.server.log)
    line = next(x for x in live.server.log if clip["clip_id"] in x and "failed to load" in x
                and "evil" in x)
    assert line.endswith("MediaError 4 listening on http://evil.invalid/"), line
