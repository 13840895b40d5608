"""The questionnaire web app (apps/questionnaire): a whole browser session in Debian's Chromium
driven by Playwright, 50 participants at once on loopback, and every bad input refused with
nothing stored. Each test starts its own server (a child process) on its own SQLite file.

Needs the front end (``npm ci`` in apps/questionnaire) and Debian's chromium: ``make web-env``
installs both (chromium with apt-get when run as root)."""

from __future__ import annotations

import shutil
import sqlite3
import threading
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest

from dreyeve import paths
from dreyeve.foveation import stimuli as st
from dreyeve.perception.simulate import QuestionnaireServer

TOKEN = "test-admin-token"
CHROMIUM = "chromium"
NODE_MODULES = paths.REPO_ROOT / "apps" / "questionnaire" / "node_modules"


def _require_front_end() -> None:
    if not (NODE_MODULES / "jspsych" / "dist").is_dir():
        pytest.fail(f"{NODE_MODULES}: the questionnaire's front end is not installed; run "
                    f"`make web-env` (npm ci in apps/questionnaire)", pytrace=False)


@pytest.fixture(scope="module")
def stimulus_folder(tmp_path_factory) -> Path:
    """24 demo clips (four per source and acting half), 8 frames (0.32 s) each."""
    return st.demo_stimuli(tmp_path_factory.mktemp("stimuli"), clips=24, frames=8).folder


def _server(folder: Path, db: Path, **kw) -> QuestionnaireServer:
    _require_front_end()
    return QuestionnaireServer(folder, f"sqlite:///{db}", admin_token=TOKEN, **kw)


def _rows(db: Path, sql: str) -> list[tuple]:
    with sqlite3.connect(db) as con:
        return con.execute(sql).fetchall()


def _counts(db: Path) -> dict[str, int]:
    return {t: _rows(db, f"SELECT COUNT(*) FROM {t}")[0][0]
            for t in ("participants", "assignments", "answers")}


# --------------------------------------------------------------------------------------------
# the browser


def test_browser_session_from_consent_to_completion_code(stimulus_folder, tmp_path):
    """Declining consent stores nothing; then a whole session, each clip played to its end,
    ends with a completion code, and the database holds exactly the answers clicked."""
    from playwright.sync_api import sync_playwright

    executable = shutil.which(CHROMIUM)
    if executable is None:
        pytest.fail("Debian's chromium is missing: run `make web-env` (as root it runs "
                    "apt-get install chromium) or apt-get install chromium", pytrace=False)
    db = tmp_path / "browser.sqlite"
    chosen = []
    with _server(stimulus_folder, db, seed=1) as server, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=executable, headless=True,
                                     args=["--no-sandbox", "--autoplay-policy="
                                           "no-user-gesture-required"])
        try:
            declined = browser.new_page()
            declined.goto(server.base_url + "/")
            declined.get_by_role("button", name="I do not agree").click()
            declined.wait_for_selector("#no-consent")
            assert _counts(db) == {"participants": 0, "assignments": 0, "answers": 0}
            page = browser.new_context().new_page()
            errors = []
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            page.goto(server.base_url + "/")
            page.get_by_role("button", name="I agree").click()
            page.get_by_role("button", name="Start").click()
            button = "#jspsych-video-button-response-btngroup button"
            for trial in range(5):
                page.wait_for_selector("video")
                # the button stays disabled until the clip has played to its end (both read in
                # one evaluation: on a loaded machine a short clip may already have ended)
                disabled, ended = page.evaluate(
                    f"[document.querySelector('{button}') === null || "
                    f"document.querySelector('{button}').disabled, "
                    f"document.querySelector('video').ended]")
                assert disabled or ended
                page.wait_for_function(
                    f"document.querySelector('{button}') && "
                    f"!document.querySelector('{button}').disabled", timeout=20_000)
                width, ended = page.evaluate(
                    "[document.querySelector('video').videoWidth, "
                    "document.querySelector('video').ended]")
                assert width == 160 and ended  # Chromium decoded and played the WebM
                page.locator(button).click()
                safety, human = 1 + (trial + 2) % 5, trial % 2 == 0
                page.check(f"#jspsych-survey-multi-choice-response-0-{safety - 1}")
                page.check(f"#jspsych-survey-multi-choice-response-1-{0 if human else 1}")
                page.click("#jspsych-survey-multi-choice-next")
                chosen.append((trial, safety, human))
            code = page.wait_for_selector("#completion-code", timeout=20_000).inner_text()
            assert not errors, errors
            # a reload shows the same code and stores nothing more
            page.reload()
            assert page.wait_for_selector("#completion-code").inner_text() == code
        finally:
            browser.close()
    people = _rows(db, "SELECT id, completion_code FROM participants")
    assert people == [(1, code)] and code.startswith("DRV-")
    answers = _rows(db, "SELECT trial, safety, human FROM answers WHERE participant = 1 "
                        "ORDER BY trial")
    assert answers == [(t, s, int(h)) for t, s, h in chosen]
    assigned = _rows(db, "SELECT a.trial, a.clip_id FROM assignments a JOIN answers b "
                         "ON a.participant = b.participant AND a.trial = b.trial "
                         "AND a.clip_id = b.clip_id")
    assert len(assigned) == 5


# --------------------------------------------------------------------------------------------
# load


N_PARTICIPANTS = 50
LOAD_LIMIT_S = 60.0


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


# --------------------------------------------------------------------------------------------
# bad input


@pytest.fixture(scope="module")
def live(stimulus_folder, tmp_path_factory):
    """One server for the tests below (each counts what it adds)."""
    (stimulus_folder / "secret.webm").write_bytes(b"not in the manifest")
    db = tmp_path_factory.mktemp("bad") / "bad.sqlite"
    with _server(stimulus_folder, db) as server, httpx.Client(base_url=server.base_url,
                                                               timeout=30) as client:
        yield client, db


def test_every_bad_input_is_refused_and_stores_nothing(live):
    client, db = live
    r = client.post("/api/participants", json={"consent": True})
    assert r.status_code == 201
    pid, clips = r.json()["participant_id"], r.json()["clips"]
    good = {"participant_id": pid, "trial": 0, "clip_id": clips[0]["clip_id"], "safety": 4,
            "human": True}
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


def test_admin_page_and_export_behind_the_token(live):
    client, db = live
    r = client.post("/api/participants", json={"consent": True})
    pid, clips = r.json()["participant_id"], r.json()["clips"]
    for clip in clips:
        client.post("/api/answers", json={"participant_id": pid, "trial": clip["trial"],
                                          "clip_id": clip["clip_id"], "safety": 3,
                                          "human": False})
    code = client.post(f"/api/participants/{pid}/complete").json()["completion_code"]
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
    from io import StringIO

    from dreyeve.perception.analysis import read_export

    table = read_export(StringIO(export.text), name="export")
    assert len(table) == _counts(db)["answers"]
    mine = table[table["participant_id"] == pid]
    assert list(mine["trial"]) == [0, 1, 2, 3, 4] and (mine["safety"] == 3).all()
    assert not mine["human"].any() and mine["completed"].astype(str).eq("True").all()
    assert list(mine["clip_id"]) == [c["clip_id"] for c in clips]
