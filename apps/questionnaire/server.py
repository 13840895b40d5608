"""The DR(eye)VE perceptual experiment (thesis Sec. 3.4) as a browser questionnaire: a FastAPI
server with a database (:mod:`database`) and a jsPsych front end (``static/``, jsPsych from
``node_modules``, installed by ``npm ci`` from ``package-lock.json``).

    python apps/questionnaire/server.py --profile default            # the profile's stimuli
    python apps/questionnaire/server.py --stimuli data/stimuli/<key>  # a stimulus folder

A participant consents, gets an anonymous id and five clips chosen by the server (the map
source with the fewest assignments so far, then the acting or non-acting half of it with the
fewest, then its least-watched clip; ties drawn at random), watches each clip to its end and
answers the thesis's two questions after it, then receives a completion code.

**Repeat visits.** The page keeps the participant's id in the browser's ``localStorage``, which
every tab and window of one browser profile shares on this site: reopening the link (a reload,
a new tab, another day) resumes the same participant at its first unanswered clip, or shows its
completion code once it has one; it never registers a second participant. A different browser,
a private window or cleared site data looks like a new person to the server; the per-client
registration limit (``--registration-limit``, by client address) bounds how often that can
happen.

**Watching.** The page reports when a clip starts and ends playing (``POST /api/plays``). The
server accepts an answer only for a clip it saw played to its end: a start and an end at least
the clip's duration apart (``frames / fps``, less :data:`WATCH_TOLERANCE` of it and
:data:`WATCH_SLACK_S`), with no other clip of the participant started in between. A script
therefore cannot finish faster than the clips last. A clip that fails to load in the browser is
reported as an ``error`` play event (logged on the server's stderr and kept in ``plays``); the
page says so and moves on, and the completion code counts such a trial as done (the admin page
lists the clips that failed).

HTTP API (JSON). Every error, whatever its cause (a refused value, an unknown path or method, a
body that is not JSON or is over :data:`MAX_BODY_BYTES`, chunked or not), is a 4xx (or 5xx for
a server fault) with the body ``{"error": message}`` and changes nothing:

* ``GET  /api/config``: the questions and the number of clips.
* ``POST /api/participants`` ``{"consent": true}``: a new participant, its id and clips (each
  with ``trial, clip_id, url, duration_s``); 429 with ``Retry-After`` past the client's limit.
* ``GET  /api/participants/{id}``: its clips, the trials answered, the trials whose clip failed
  to load (``failed``) and its code (to resume).
* ``POST /api/plays`` ``{"participant_id", "trial", "clip_id", "event": "start"|"end"|"error",
  "detail"?}``: one play event; the answer of an ``end`` says whether the clip now counts as
  watched (``"watched": true|false``).
* ``POST /api/answers`` ``{"participant_id", "trial", "clip_id", "safety": 1-5, "human":
  true|false, "response_ms"?}``: stores one answer in one transaction; 409 when the clip was not
  watched to its end. The same answer sent again, before or after completion, is accepted and
  stored once (200 and ``"stored": false`` instead of 201); a different answer to an answered
  trial is refused (409).
* ``POST /api/participants/{id}/complete``: 200 and the completion code, once every clip is
  answered (or failed to load); a replay returns 200 and the same code.
* ``GET  /clips/{clip_id}.webm``: a clip of the manifest, from the stimulus folder only.
* ``GET  /admin``, ``GET /admin/export.csv``: counts and every answer with its clip's manifest
  fields, behind the admin token (``Authorization: Bearer <token>`` or ``?token=``, URL-encoded).
  Text cells of the export that begin with ``= + - @``, a tab or a carriage return get a leading
  ``'`` (spreadsheets would run them as formulas); ``answered_at`` is ISO 8601 with its offset.

Every response carries a Content-Security-Policy (this origin only), ``X-Frame-Options: DENY``,
``X-Content-Type-Options: nosniff`` and ``Referrer-Policy: no-referrer``; ``/vendor/`` serves
only the built jsPsych files ``static/index.html`` loads (:data:`VENDOR_FILES`).

Start-up failures (the port in use, a bad database URL, a file that is not a database, a path
that cannot be written, a bad manifest row) end the process with one line naming the cause.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import csv
import datetime as dt
import errno
import html
import io
import json
import math
import os
import random
import re
import secrets
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Annotated, Literal
from urllib.parse import quote

from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from starlette.exceptions import HTTPException as StarletteHTTPException

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from database import (  # noqa: E402
    CLIP_COLUMNS,
    Answer,
    Assignment,
    Clip,
    Meta,
    Participant,
    Play,
    View,
    as_utc,
    initialise,
    make_engine,
)

STATIC_DIR = HERE / "static"
NODE_MODULES = HERE / "node_modules"
#: The built jsPsych files ``static/index.html`` loads, relative to ``node_modules``: all that
#: ``/vendor/`` serves.
VENDOR_FILES = ("jspsych/css/jspsych.css", "jspsych/dist/index.browser.min.js",
                "@jspsych/plugin-html-button-response/dist/index.browser.min.js",
                "@jspsych/plugin-video-button-response/dist/index.browser.min.js",
                "@jspsych/plugin-survey-multi-choice/dist/index.browser.min.js",
                "@jspsych/plugin-call-function/dist/index.browser.min.js")
#: Clips each participant watches (thesis Sec. 3.4.1).
CLIPS_PER_PARTICIPANT = 5
#: The thesis's two questions (Secs. 3.4.1 and 3.4.4), asked after every clip.
QUESTION_SAFETY = ("If you were sitting in the same car of the driver whose attention behavior "
                   "you just observed, how safe would you feel? (rate from 1 to 5)")
QUESTION_HUMAN = "Would you say the observed attention behavior comes from a human driver?"
SAFETY_LABELS = {1: "1 (not safe at all)", 2: "2", 3: "3", 4: "4", 5: "5 (completely safe)"}
#: Largest request body accepted (bytes), with or without Content-Length.
MAX_BODY_BYTES = 16 * 1024
#: Columns of the answers export, in order.
EXPORT_COLUMNS = ("participant", "participant_id", "trial", "clip_id", "source", "acting", "run",
                  "driver", "landscape", "time_of_day", "weather", "kept_resolution", "safety",
                  "human", "response_ms", "answered_at", "completed")
ADMIN_TOKEN_ENV = "QUESTIONNAIRE_ADMIN_TOKEN"
#: Frame rate of clips whose stimulus folder has no ``settings.json`` (the roof camera's).
DEFAULT_FPS = 25.0
#: A play counts as watched when its end comes at least ``(1 - WATCH_TOLERANCE) * duration -
#: WATCH_SLACK_S`` after its start (the page's two requests travel separately).
WATCH_TOLERANCE = 0.1
WATCH_SLACK_S = 0.05
#: Play events kept per trial (a reload replays a clip; more is a script).
MAX_PLAYS_PER_TRIAL = 40
#: Registrations one client address may make per window (``--registration-limit``).
DEFAULT_REGISTRATION_LIMIT = (20, 3600.0)
#: Characters that make a spreadsheet read a cell as a formula.
FORMULA_PREFIXES = ("=", "+", "-", "@", "\t", "\r")
SECURITY_HEADERS = (
    ("content-security-policy",
     "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
     "img-src 'self' data:; font-src 'self' data:; media-src 'self' blob:; connect-src 'self'; object-src 'none'; "
     "base-uri 'none'; form-action 'self'; frame-ancestors 'none'"),
    ("x-frame-options", "DENY"),
    ("x-content-type-options", "nosniff"),
    ("referrer-policy", "no-referrer"),
)

_ID = r"^[A-Za-z0-9_-]{1,64}$"
_CLIP_ID = re.compile(r"[A-Za-z0-9_-]{1,64}")
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")
_CLIP_FILE = re.compile(r"^(?P<clip>[A-Za-z0-9_-]{1,64})\.webm$")


class ConsentIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    consent: Annotated[bool, Field(strict=True)]


class TrialIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    participant_id: Annotated[str, Field(strict=True, pattern=_ID)]
    trial: Annotated[int, Field(strict=True, ge=0, le=CLIPS_PER_PARTICIPANT - 1)]
    clip_id: Annotated[str, Field(strict=True, pattern=_ID)]


class AnswerIn(TrialIn):
    safety: Annotated[int, Field(strict=True, ge=1, le=5)]
    human: Annotated[bool, Field(strict=True)]
    response_ms: Annotated[int | None, Field(strict=True, ge=0, le=86_400_000)] = None


class PlayIn(TrialIn):
    event: Literal["start", "end", "error"]
    detail: Annotated[str, Field(strict=True, max_length=300)] = ""


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


def _error(status: int, message: str) -> HTTPException:
    return HTTPException(status_code=status, detail=message)


def _fps(stimuli_dir: Path) -> float:
    """The clips' frame rate: ``settings.json``'s ``fps``, else :data:`DEFAULT_FPS`."""
    from dreyeve.foveation.stimuli import SETTINGS_FILE

    path = stimuli_dir / SETTINGS_FILE
    if not path.is_file():
        return DEFAULT_FPS
    try:
        fps = float(json.loads(path.read_text(encoding="utf-8"))["settings"]["fps"])
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: no settings.fps ({exc})") from None
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"{path}: settings.fps {fps!r} is not a positive frame rate")
    return fps


def load_clips(stimuli_dir: Path) -> list[dict]:
    """The manifest's clips, checked by :func:`dreyeve.foveation.stimuli.read_manifest` and
    here for what the questionnaire needs: ids of 1-64 characters of ``[A-Za-z0-9_-]`` (the
    only ids a clip URL and an answer can carry), whole ``run``, ``start`` and ``frames``
    (``frames`` >= 1) and a ``kept_resolution`` in [0, 1]. Adds ``duration_s``.

    Raises:
        ValueError: naming the manifest's file and line (the header is line 1).
    """
    from dreyeve.foveation.stimuli import MANIFEST_FILE, read_manifest

    table = read_manifest(stimuli_dir)
    fps = _fps(stimuli_dir)
    where = stimuli_dir / MANIFEST_FILE
    rows = []
    for i, row in enumerate(table.to_dict("records")):
        line = i + 2
        clip_id = str(row["clip_id"])
        if not _CLIP_ID.fullmatch(clip_id):
            raise ValueError(f"{where}: line {line}: clip id {clip_id!r} is not 1-64 characters "
                             f"of [A-Za-z0-9_-], so no participant could answer it")
        out = {}
        for c in CLIP_COLUMNS:
            value = row[c]
            if c == "acting":
                out[c] = bool(value)
            elif c in ("run", "start", "frames"):
                number = float(value) if _numeric(value) else math.nan
                if not (math.isfinite(number) and number == int(number)
                        and number >= (1 if c == "frames" else 0)):
                    raise ValueError(f"{where}: line {line}: {c} {value!r} is not a whole "
                                     f"number{' >= 1' if c == 'frames' else ''}")
                out[c] = int(number)
            elif c == "kept_resolution":
                number = float(value) if _numeric(value) else math.nan
                if not (math.isfinite(number) and 0.0 <= number <= 1.0):
                    raise ValueError(f"{where}: line {line}: kept_resolution {value!r} is not "
                                     f"a number in [0, 1]")
                out[c] = number
            else:
                out[c] = str(value)
        out["duration_s"] = out["frames"] / fps
        rows.append(out)
    return rows


def _numeric(value) -> bool:
    try:
        float(value)
    except (TypeError, ValueError):
        return False
    return True


def check_front_end() -> None:
    """Raise naming the fix when the jsPsych files are not installed."""
    missing = [f for f in VENDOR_FILES if not (NODE_MODULES / f).is_file()]
    if missing:
        raise RuntimeError(
            f"{NODE_MODULES}: missing {', '.join(missing)}; install the front end with "
            f"`make web-env` (npm ci in apps/questionnaire)")


def spreadsheet_safe(value):
    """``value``, with a leading ``'`` when it is text a spreadsheet would read as a formula."""
    if isinstance(value, str) and value.startswith(FORMULA_PREFIXES):
        return "'" + value
    return value


def parse_registration_limit(text: str) -> tuple[int, float] | None:
    """``"COUNT/SECONDS"`` (``"20/3600"``) -> ``(20, 3600.0)``; ``"off"`` or ``"0"`` -> None."""
    if text.strip().lower() in ("off", "0", "none"):
        return None
    m = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+(?:\.\d*)?)\s*", text)
    if not m or int(m.group(1)) < 1 or float(m.group(2)) <= 0:
        raise ValueError(f"--registration-limit {text!r}: give COUNT/SECONDS (20/3600) or off")
    return int(m.group(1)), float(m.group(2))


class RegistrationLimit:
    """At most ``count`` registrations per client address in any ``window_s`` seconds."""

    #: Addresses remembered before the oldest are forgotten.
    MAX_CLIENTS = 100_000

    def __init__(self, count: int, window_s: float):
        self.count, self.window_s = count, window_s
        self.seen: collections.OrderedDict[str, collections.deque] = collections.OrderedDict()
        self.lock = threading.Lock()

    def admit(self, client: str) -> float:
        """0.0 (and counted) when ``client`` may register now, else the seconds to wait."""
        now = time.monotonic()
        with self.lock:
            times = self.seen.pop(client, None) or collections.deque()
            while times and times[0] <= now - self.window_s:
                times.popleft()
            self.seen[client] = times
            while len(self.seen) > self.MAX_CLIENTS:
                self.seen.popitem(last=False)
            if len(times) >= self.count:
                return max(0.001, times[0] + self.window_s - now)
            times.append(now)
            return 0.0


def _json_response(status: int, message: str, headers=None) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status, headers=headers)


class Guard:
    """ASGI middleware: refuses a body over ``limit`` bytes while reading it (a Content-Length
    over the limit at once; a chunked body as soon as its chunks pass it, without reading the
    rest) and adds :data:`SECURITY_HEADERS` (and ``Cache-Control: no-store`` on ``/api/`` and
    ``/admin``) to every response."""

    def __init__(self, app, limit: int = MAX_BODY_BYTES):
        self.app, self.limit = app, limit

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        no_store = scope["path"].startswith(("/api/", "/admin"))

        async def send_guarded(message) -> None:
            if message["type"] == "http.response.start":
                names = {k.lower() for k, _ in message.get("headers", [])}
                extra = [(k.encode(), v.encode()) for k, v in SECURITY_HEADERS
                         if k.encode() not in names]
                if no_store:
                    extra.append((b"cache-control", b"no-store"))
                message = {**message, "headers": [*message.get("headers", []), *extra]}
            await send(message)

        too_large = _json_response(413, f"request body over {self.limit} bytes",
                                   headers={"Connection": "close"})
        length = dict(scope["headers"]).get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > self.limit):
            await too_large(scope, receive, send_guarded)
            return
        chunks, total = [], 0
        while True:
            message = await receive()
            if message["type"] != "http.request":
                return  # the client went away
            chunk = message.get("body", b"")
            total += len(chunk)
            if total > self.limit:
                await too_large(scope, receive, send_guarded)
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        delivered = False

        async def replay():
            nonlocal delivered
            if not delivered:
                delivered = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send_guarded)


class Assigner:
    """The server's choice of clips for a new participant (module docstring), made inside the
    transaction that creates the participant."""

    def __init__(self, clips: list[dict], per_participant: int, seed: int | None):
        if len(clips) < per_participant:
            raise ValueError(f"the stimulus set has {len(clips)} clips; each participant "
                             f"watches {per_participant}")
        self.cells: dict[str, dict[bool, list[str]]] = {}
        for row in clips:
            self.cells.setdefault(row["source"], {}).setdefault(row["acting"], []).append(
                row["clip_id"])
        self.per_participant = per_participant
        self.rng = random.Random(seed) if seed is not None else random.SystemRandom()
        self.lock = threading.Lock()

    def _least(self, options, key):
        low = min(key(o) for o in options)
        return self.rng.choice(sorted(o for o in options if key(o) == low))

    def choose(self, counts: dict[str, int]) -> list[str]:
        """The clips of one participant, given how often each clip was assigned so far."""
        counts = dict(counts)
        chosen: list[str] = []

        def load(clips) -> int:
            return sum(counts.get(c, 0) for c in clips)

        with self.lock:
            for _ in range(self.per_participant):
                free = {s: {a: [c for c in v if c not in chosen] for a, v in halves.items()}
                        for s, halves in self.cells.items()}
                sources = [s for s, halves in free.items() if any(halves.values())]
                source = self._least(sources, lambda s: load(
                    c for v in self.cells[s].values() for c in v))  # noqa: B023
                halves = [a for a, v in free[source].items() if v]
                acting = self._least(halves, lambda a: load(self.cells[source][a]))  # noqa: B023
                clip = self._least(free[source][acting], lambda c: counts.get(c, 0))
                chosen.append(clip)
                counts[clip] = counts.get(clip, 0) + 1
            self.rng.shuffle(chosen)
        return chosen


def _token_of(request: Request) -> str | None:
    header = request.headers.get("authorization", "")
    if header.lower().startswith("bearer "):
        return header[7:].strip()
    return request.query_params.get("token")


def _new_public_id() -> str:
    """An anonymous participant id that starts with a letter or digit (an id starting with
    ``-`` would read as a formula in a spreadsheet)."""
    while True:
        public_id = secrets.token_urlsafe(12)
        if public_id[0].isalnum():
            return public_id


def create_app(stimuli_dir: str | os.PathLike[str], database_url: str, *, admin_token: str,
               clips_per_participant: int = CLIPS_PER_PARTICIPANT,
               seed: int | None = None,
               registration_limit: tuple[int, float] | None = DEFAULT_REGISTRATION_LIMIT
               ) -> FastAPI:
    """The questionnaire app for one stimulus folder and one database.

    Args:
        stimuli_dir: a complete stimulus set (``manifest.csv`` and its clips).
        database_url: SQLAlchemy URL (``sqlite:///path.sqlite``, ``postgresql+psycopg://...``).
        admin_token: the token of the admin page and the export.
        seed: seed of the assignment's tie-breaks (None: the system's entropy).
        registration_limit: ``(count, seconds)``: registrations one client address may make
            in any such window; None: no limit.
    """
    if not admin_token:
        raise ValueError("an admin token is required")
    if not 1 <= clips_per_participant <= CLIPS_PER_PARTICIPANT:
        raise ValueError(f"clips_per_participant must be in 1..{CLIPS_PER_PARTICIPANT}")
    check_front_end()
    stimuli = Path(stimuli_dir).resolve()
    clips = load_clips(stimuli)
    clip_files = {row["clip_id"]: stimuli / row["file"] for row in clips}
    durations = {row["clip_id"]: row["duration_s"] for row in clips}
    engine = make_engine(database_url)
    sessions = initialise(engine, [{c: row[c] for c in CLIP_COLUMNS} for row in clips])
    assigner = Assigner(clips, clips_per_participant, seed)
    limiter = RegistrationLimit(*registration_limit) if registration_limit else None

    @contextlib.asynccontextmanager
    async def lifespan(_app: FastAPI):
        yield
        engine.dispose()  # SQLite checkpoints its write-ahead log as the last connection closes

    app = FastAPI(title="DR(eye)VE perceptual experiment", docs_url=None, redoc_url=None,
                  openapi_url=None, lifespan=lifespan)
    app.state.engine = engine
    app.add_middleware(Guard, limit=MAX_BODY_BYTES)

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        message = str(exc.detail)
        if exc.status_code == 404 and message == "Not Found":
            message = f"no such page: {request.url.path}"
        elif exc.status_code == 405:
            message = f"method {request.method} not allowed on {request.url.path}"
        return _json_response(exc.status_code, message, headers=getattr(exc, "headers", None))

    @app.exception_handler(RequestValidationError)
    async def _invalid(_request: Request, exc: RequestValidationError) -> JSONResponse:
        parts = []
        for err in exc.errors():
            if err.get("type") == "json_invalid":
                parts.append("the body is not valid JSON")
                continue
            where = ".".join(str(p) for p in err.get("loc", ()) if p != "body") or "body"
            parts.append(f"{where}: {err.get('msg', 'invalid')}")
        return _json_response(422, "; ".join(parts) or "invalid request")

    @app.exception_handler(Exception)
    async def _fault(_request: Request, exc: Exception) -> JSONResponse:
        print(f"questionnaire: internal error: {type(exc).__name__}: {exc}", file=sys.stderr,
              flush=True)
        return _json_response(500, "internal server error")

    def participant_of(session, public_id: str) -> Participant:
        if not re.match(_ID, public_id or ""):
            raise _error(404, "unknown participant")
        p = session.execute(select(Participant).where(Participant.public_id == public_id)
                            ).scalar_one_or_none()
        if p is None:
            raise _error(404, "unknown participant")
        return p

    def assignment_of(session, p: Participant, body: TrialIn) -> Assignment:
        a = session.get(Assignment, (p.id, body.trial))
        if a is None:
            raise _error(400, f"trial {body.trial} is not one of this participant's")
        if a.clip_id != body.clip_id:
            raise _error(400, f"trial {body.trial} shows clip {a.clip_id}, not {body.clip_id}")
        return a

    def clip_urls(session, p: Participant) -> list[dict]:
        rows = session.execute(select(Assignment).where(Assignment.participant == p.id)
                               .order_by(Assignment.trial)).scalars().all()
        return [{"trial": a.trial, "clip_id": a.clip_id, "url": f"/clips/{a.clip_id}.webm",
                 "duration_s": durations[a.clip_id]} for a in rows]

    def failed_trials(session, p: Participant) -> list[int]:
        """Trials whose clip failed to load in the browser and that have no answer."""
        answered = select(Answer.trial).where(Answer.participant == p.id)
        return sorted(session.execute(
            select(Play.trial).distinct().where(Play.participant == p.id, Play.kind == "error",
                                                Play.trial.not_in(answered))).scalars().all())

    @app.get("/api/health")
    def health() -> dict:
        return {"status": "ok", "clips": len(clips)}

    @app.get("/api/config")
    def config() -> dict:
        return {"clips_per_participant": clips_per_participant,
                "question_safety": QUESTION_SAFETY, "question_human": QUESTION_HUMAN,
                "safety_labels": [SAFETY_LABELS[k] for k in sorted(SAFETY_LABELS)]}

    @app.post("/api/participants", status_code=201)
    def new_participant(body: ConsentIn, request: Request) -> dict:
        if body.consent is not True:
            raise _error(400, "consent is required to take part; nothing was stored")
        if limiter is not None:
            wait_s = limiter.admit(request.client.host if request.client else "")
            if wait_s:
                raise HTTPException(429, f"too many registrations from this address; try again "
                                         f"in {math.ceil(wait_s)} s",
                                    headers={"Retry-After": str(math.ceil(wait_s))})
        with sessions.begin() as session:
            session.execute(select(Meta).where(Meta.key == "assignment").with_for_update()
                            ).scalar_one()
            counts = dict(session.execute(select(Assignment.clip_id, func.count())
                                          .group_by(Assignment.clip_id)).all())
            p = Participant(public_id=_new_public_id(), created_at=_now())
            session.add(p)
            session.flush()
            for trial, clip_id in enumerate(assigner.choose(counts)):
                session.add(Assignment(participant=p.id, trial=trial, clip_id=clip_id))
            session.flush()
            return {"participant_id": p.public_id, "clips": clip_urls(session, p)}

    @app.get("/api/participants/{public_id}")
    def participant_state(public_id: str) -> dict:
        with sessions.begin() as session:
            p = participant_of(session, public_id)
            answered = session.execute(select(Answer.trial).where(Answer.participant == p.id)
                                       ).scalars().all()
            return {"participant_id": p.public_id, "clips": clip_urls(session, p),
                    "answered": sorted(answered), "failed": failed_trials(session, p),
                    "completion_code": p.completion_code}

    @app.post("/api/plays")
    def play(body: PlayIn) -> dict:
        now = time.time()
        with sessions.begin() as session:
            p = participant_of(session, body.participant_id)
            assignment_of(session, p, body)
            if p.completed_at is not None:
                return {"recorded": False, "watched": session.get(View, (p.id, body.trial))
                        is not None}
            n = session.scalar(select(func.count()).select_from(Play).where(
                Play.participant == p.id, Play.trial == body.trial))
            if n >= MAX_PLAYS_PER_TRIAL:
                raise _error(429, f"trial {body.trial}: more than {MAX_PLAYS_PER_TRIAL} play "
                                  f"events")
            detail = _CONTROL.sub(" ", body.detail).strip()  # one log line, whatever was sent
            session.add(Play(participant=p.id, trial=body.trial, kind=body.event, at_s=now,
                             detail=detail or None))
            if body.event == "error":
                print(f"questionnaire: clip {body.clip_id} failed to load for participant "
                      f"{p.id} (trial {body.trial}): {detail or 'no detail'}",
                      file=sys.stderr, flush=True)
                return {"recorded": True}
            watched = session.get(View, (p.id, body.trial)) is not None
            if body.event == "end" and not watched:
                started = session.scalar(select(func.max(Play.at_s)).where(
                    Play.participant == p.id, Play.trial == body.trial, Play.kind == "start"))
                need = (1.0 - WATCH_TOLERANCE) * durations[body.clip_id] - WATCH_SLACK_S
                if started is not None and now - started >= need:
                    others = session.scalar(select(func.count()).select_from(Play).where(
                        Play.participant == p.id, Play.trial != body.trial,
                        Play.kind == "start", Play.at_s > started, Play.at_s <= now))
                    if not others:
                        session.add(View(participant=p.id, trial=body.trial,
                                         started_s=started, ended_s=now))
                        watched = True
            return {"recorded": True, "watched": watched}

    def same(a: Answer, body: AnswerIn) -> bool:
        return (a.clip_id, a.safety, bool(a.human)) == (body.clip_id, body.safety, body.human)

    @app.post("/api/answers", status_code=201)
    def answer(body: AnswerIn, response: Response) -> dict:
        try:
            with sessions.begin() as session:
                p = participant_of(session, body.participant_id)
                assignment_of(session, p, body)
                existing = session.get(Answer, (p.id, body.trial))
                if existing is not None:
                    if same(existing, body):
                        response.status_code = 200
                        return {"stored": False, "trial": body.trial}
                    raise _error(409, f"trial {body.trial} was already answered differently")
                if p.completed_at is not None:
                    raise _error(409, "this participant has completed the questionnaire")
                if session.get(View, (p.id, body.trial)) is None:
                    raise _error(409, f"trial {body.trial}: clip {body.clip_id} has not been "
                                      f"played to its end ({durations[body.clip_id]:.2f} s "
                                      f"from a play start to a play end); nothing was stored")
                session.add(Answer(participant=p.id, trial=body.trial, clip_id=body.clip_id,
                                   safety=body.safety, human=body.human,
                                   response_ms=body.response_ms, answered_at=_now()))
        except IntegrityError:  # a concurrent duplicate on a database without BEGIN IMMEDIATE
            with sessions.begin() as session:
                p = participant_of(session, body.participant_id)
                existing = session.get(Answer, (p.id, body.trial))
                if existing is not None and same(existing, body):
                    response.status_code = 200
                    return {"stored": False, "trial": body.trial}
            raise _error(409, f"trial {body.trial} was already answered differently") from None
        return {"stored": True, "trial": body.trial}

    @app.post("/api/participants/{public_id}/complete")
    def complete(public_id: str) -> dict:
        for _attempt in range(3):
            try:
                with sessions.begin() as session:
                    p = participant_of(session, public_id)
                    if p.completion_code is None:
                        n_assigned = session.scalar(select(func.count()).select_from(Assignment)
                                                    .where(Assignment.participant == p.id))
                        n_answered = session.scalar(select(func.count()).select_from(Answer)
                                                    .where(Answer.participant == p.id))
                        n_done = n_answered + len(failed_trials(session, p))
                        if n_done < n_assigned:
                            raise _error(409, f"{n_assigned - n_done} of {n_assigned} "
                                              f"clips are not answered yet")
                        p.completion_code = "DRV-" + secrets.token_hex(4).upper()
                        p.completed_at = _now()
                    return {"completion_code": p.completion_code}
            except IntegrityError:  # the code collided with another one: draw again
                continue
        raise _error(503, "could not issue a completion code; try again")

    @app.api_route("/clips/{name}", methods=["GET", "HEAD"])
    def clip(name: str) -> FileResponse:
        m = _CLIP_FILE.match(name)
        path = clip_files.get(m.group("clip")) if m else None
        if path is None or path.parent != stimuli or not path.is_file():
            raise _error(404, "no such clip")
        return FileResponse(path, media_type="video/webm")

    vendor = {name: NODE_MODULES / name for name in VENDOR_FILES}

    @app.api_route("/vendor/{name:path}", methods=["GET", "HEAD"])
    def vendor_file(name: str) -> FileResponse:
        path = vendor.get(name)
        if path is None or not path.is_file():
            raise _error(404, f"no such page: /vendor/{name}")
        return FileResponse(path, media_type="text/css" if name.endswith(".css")
                            else "text/javascript")

    def check_admin(request: Request) -> None:
        token = _token_of(request)
        if not token:
            raise HTTPException(401, "admin token required",
                                headers={"WWW-Authenticate": "Bearer"})
        if not secrets.compare_digest(token.encode(), admin_token.encode()):
            raise _error(403, "wrong admin token")

    def export_rows(session) -> list[dict]:
        q = (select(Answer, Participant, Clip)
             .join(Participant, Participant.id == Answer.participant)
             .join(Clip, Clip.clip_id == Answer.clip_id)
             .order_by(Answer.participant, Answer.trial))
        rows = []
        for a, p, c in session.execute(q).all():
            row = {"participant": p.id, "participant_id": p.public_id, "trial": a.trial,
                   "clip_id": a.clip_id, "source": c.source, "acting": c.acting,
                   "run": c.run, "driver": c.driver, "landscape": c.landscape,
                   "time_of_day": c.time_of_day, "weather": c.weather,
                   "kept_resolution": c.kept_resolution, "safety": a.safety,
                   "human": bool(a.human), "response_ms": a.response_ms,
                   "answered_at": as_utc(a.answered_at).isoformat(),
                   "completed": p.completion_code is not None}
            rows.append({k: spreadsheet_safe(v) for k, v in row.items()})
        return rows

    @app.get("/admin/export.csv")
    def export(request: Request) -> Response:
        check_admin(request)
        with sessions.begin() as session:
            rows = export_rows(session)
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=list(EXPORT_COLUMNS), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        return Response(buf.getvalue(), media_type="text/csv",
                        headers={"Content-Disposition": "attachment; filename=answers.csv"})

    @app.get("/admin", response_class=HTMLResponse)
    def admin(request: Request) -> str:
        check_admin(request)
        with sessions.begin() as session:
            n_part = session.scalar(select(func.count()).select_from(Participant))
            n_done = session.scalar(select(func.count()).select_from(Participant)
                                    .where(Participant.completion_code.is_not(None)))
            per_source = session.execute(
                select(Clip.source, Clip.acting, func.count(Assignment.clip_id),
                       func.count(Answer.trial))
                .select_from(Assignment)
                .join(Clip, Clip.clip_id == Assignment.clip_id)
                .outerjoin(Answer, (Answer.participant == Assignment.participant)
                           & (Answer.trial == Assignment.trial))
                .group_by(Clip.source, Clip.acting).order_by(Clip.source, Clip.acting)).all()
            failures = session.execute(
                select(Assignment.clip_id, func.count())
                .join(Play, (Play.participant == Assignment.participant)
                      & (Play.trial == Assignment.trial))
                .where(Play.kind == "error").group_by(Assignment.clip_id)
                .order_by(Assignment.clip_id)).all()
        link = html.escape(quote(_token_of(request) or "", safe=""))
        rows = "".join(f"<tr><td>{html.escape(s)}</td><td>{'acting' if a else 'non-acting'}"
                       f"</td><td>{n}</td><td>{k}</td></tr>" for s, a, n, k in per_source)
        failed = ", ".join(f"{html.escape(c)} ({n})" for c, n in failures) or "none"
        return (f"<!doctype html><html><head><meta charset='utf-8'><title>Questionnaire admin"
                f"</title></head><body><h1>DR(eye)VE questionnaire</h1>"
                f"<p>{len(clips)} clips; {n_part} participants, {n_done} completed.</p>"
                f"<table border='1'><tr><th>source</th><th>clips</th>"
                f"<th>assignments</th><th>answers</th></tr>{rows}</table>"
                f"<p id='failed-clips'>Clips that failed to load (reports): {failed}</p>"
                f"<p><a href='/admin/export.csv?token={link}'>Export every answer (CSV)</a>"
                f"</p></body></html>")

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon() -> Response:
        return Response(status_code=204)

    @app.get("/", response_class=HTMLResponse)
    def index() -> FileResponse:
        return FileResponse(STATIC_DIR / "index.html", media_type="text/html")

    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")
    return app


def profile_stimuli(profile: str, *, progress: bool = True) -> Path:
    """The stimulus folder of a params profile (made when missing, as notebook 10 makes it:
    notebook 10's parameters under ``profile``, its ``models_from`` notebook's model as the
    prediction source when ``stimulus_prediction`` names it)."""
    from dreyeve import data, experiments
    from dreyeve.foveation import stimuli
    from dreyeve.study import profiles

    params = experiments.notebook_parameters("10_perceptual_experiment", profile)
    dataset = data.open_dataset(profiles.dataset_root(params))
    model = None
    if params["stimulus_prediction"] == stimuli.MODEL_PREDICTION:
        model = experiments.load_models(params["models_from"], profile=profile, dataset=dataset,
                                        progress=progress).predictor(
            "multibranch", dataset, table_name=stimuli.MODEL_PREDICTION)
    return stimuli.profile_stimulus_set(dataset, params, model=model, progress=progress).folder


def listening_socket(host: str, port: int) -> socket.socket:
    """A TCP socket listening on ``(host, port)`` with ``TCP_NODELAY``: set on it (Linux hands
    it to accepted connections) and made with ``IPPROTO_TCP`` so that asyncio sets it on every
    accepted connection too. Without it a keep-alive response waits for the client's delayed
    ACK (~40 ms on Linux) between its header and body writes."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.bind((host, port))
        sock.listen(128)
    except BaseException:
        sock.close()
        raise
    return sock


def startup_failure(exc: BaseException, *, host: str, port: int, url: str) -> str:
    """One line naming why the server could not start."""
    from sqlalchemy.exc import ArgumentError, DBAPIError, NoSuchModuleError

    def first_line(x) -> str:
        text = str(x).strip().splitlines()
        return text[0] if text else type(x).__name__

    if isinstance(exc, ArgumentError | NoSuchModuleError):
        return f"bad --database-url {url!r}: {first_line(exc)}"
    if isinstance(exc, DBAPIError):
        cause = first_line(exc.orig)
        if "not a database" in cause:
            cause += " (the file exists but is not a SQLite database)"
        return f"database {url}: {cause}"
    if isinstance(exc, OSError) and exc.filename:
        return f"{exc.filename}: {exc.strerror or first_line(exc)}"
    return first_line(exc)


def main(argv: list[str] | None = None) -> None:
    import uvicorn

    ap = argparse.ArgumentParser(description="Serve the DR(eye)VE perceptual questionnaire.")
    where = ap.add_mutually_exclusive_group(required=True)
    where.add_argument("--stimuli", help="a stimulus folder (manifest.csv and its clips)")
    where.add_argument("--profile", help="a params profile: its stimuli, made when missing")
    ap.add_argument("--database-url", default=None,
                    help="SQLAlchemy URL (default: sqlite:///data/questionnaire/<name>.sqlite)")
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=8000, help="0: any free port (printed)")
    ap.add_argument("--admin-token", default=os.environ.get(ADMIN_TOKEN_ENV, ""),
                    help=f"token of /admin (default ${ADMIN_TOKEN_ENV}; generated if empty)")
    ap.add_argument("--seed", type=int, default=None, help="seed of the assignment tie-breaks")
    ap.add_argument("--clips-per-participant", type=int, default=CLIPS_PER_PARTICIPANT)
    count, window = DEFAULT_REGISTRATION_LIMIT
    ap.add_argument("--registration-limit", default=f"{count}/{window:g}",
                    help="registrations per client address per seconds, COUNT/SECONDS "
                         "(default %(default)s; behind a proxy every client shares its "
                         "address), or off")
    args = ap.parse_args(argv)

    def fail(message: str) -> None:
        print(f"questionnaire: {message}", file=sys.stderr, flush=True)
        sys.exit(2)

    url, sock = args.database_url or "", None
    try:
        limit = parse_registration_limit(args.registration_limit)
        sock = listening_socket(args.host, args.port)
        from dreyeve import paths

        folder = Path(args.stimuli) if args.stimuli else profile_stimuli(args.profile)
        url = args.database_url or (
            f"sqlite:///{paths.DATA_DIR / 'questionnaire' / (args.profile or folder.name)}"
            f".sqlite")
        if url.startswith("sqlite:///") and url != "sqlite:///:memory:":
            parent = Path(url.removeprefix("sqlite:///")).parent
            try:
                parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                fail(f"database {url}: cannot create its folder {parent}: "
                     f"{exc.strerror or exc}")
        token = args.admin_token or secrets.token_urlsafe(16)
        app = create_app(folder, url, admin_token=token,
                         clips_per_participant=args.clips_per_participant, seed=args.seed,
                         registration_limit=limit)
    except OSError as exc:
        if sock is not None:
            sock.close()
        if exc.errno == errno.EADDRINUSE and sock is None:
            fail(f"cannot listen on {args.host}:{args.port}: the port is in use")
        elif sock is None:
            fail(f"cannot listen on {args.host}:{args.port}: {exc.strerror or exc}")
        fail(startup_failure(exc, host=args.host, port=args.port, url=url))
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:  # noqa: BLE001 - one line, not a traceback, for any cause
        if sock is not None:
            sock.close()
        fail(startup_failure(exc, host=args.host, port=args.port, url=url))
    host, port = sock.getsockname()[:2]
    base = f"http://{host}:{port}"
    print(f"questionnaire: {len(app.routes)} routes, stimuli {folder}, database {url}",
          flush=True)
    print(f"listening on {base}/  (admin: {base}/admin?token={quote(token, safe='')})",
          flush=True)
    config = uvicorn.Config(app, log_level="warning", access_log=False)
    uvicorn.Server(config).run(sockets=[sock])


if __name__ == "__main__":
    main()
