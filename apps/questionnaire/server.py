"""The DR(eye)VE perceptual experiment (thesis Sec. 3.4) as a browser questionnaire: a FastAPI
server with a database (:mod:`database`) and a jsPsych front end (``static/``, jsPsych from
``node_modules``, installed by ``npm ci`` from ``package-lock.json``).

    python apps/questionnaire/server.py --profile default            # the profile's stimuli
    python apps/questionnaire/server.py --stimuli data/stimuli/<key>  # a stimulus folder

A participant consents, gets an anonymous id and five clips chosen by the server (the map
source with the fewest assignments so far, then the acting or non-acting half of it with the
fewest, then its least-watched clip; ties drawn at random), watches each clip to its end and
answers the thesis's two questions after it, then receives a completion code.

HTTP API (JSON; every error is a 4xx with ``{"error": message}`` and changes nothing):

* ``GET  /api/config``: the questions and the number of clips.
* ``POST /api/participants`` ``{"consent": true}``: a new participant, its id and clips.
* ``GET  /api/participants/{id}``: its clips, the trials answered and its code (to resume).
* ``POST /api/answers`` ``{"participant_id", "trial", "clip_id", "safety": 1-5, "human":
  true|false, "response_ms"?}``: stores one answer in one transaction; the same answer sent again
  is accepted and stored once (200 instead of 201); a different answer to an answered trial is
  refused (409).
* ``POST /api/participants/{id}/complete``: the completion code, once every clip is answered
  (the same code on every call).
* ``GET  /clips/{clip_id}.webm``: a clip of the manifest, from the stimulus folder only.
* ``GET  /admin``, ``GET /admin/export.csv``: counts and every answer with its clip's manifest
  fields, behind the admin token (``Authorization: Bearer <token>`` or ``?token=``).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import datetime as dt
import html
import io
import os
import random
import re
import secrets
import socket
import sys
import threading
from pathlib import Path
from typing import Annotated

from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from database import (  # noqa: E402
    CLIP_COLUMNS,
    Answer,
    Assignment,
    Clip,
    Meta,
    Participant,
    initialise,
    make_engine,
)

STATIC_DIR = HERE / "static"
NODE_MODULES = HERE / "node_modules"
#: The jsPsych packages the front end loads (``package.json``), served under ``/vendor/``.
VENDOR_PACKAGES = ("jspsych", "@jspsych/plugin-html-button-response",
                   "@jspsych/plugin-video-button-response", "@jspsych/plugin-survey-multi-choice",
                   "@jspsych/plugin-call-function")
#: Clips each participant watches (thesis Sec. 3.4.1).
CLIPS_PER_PARTICIPANT = 5
#: The thesis's two questions (Secs. 3.4.1 and 3.4.4), asked after every clip.
QUESTION_SAFETY = ("If you were sitting in the same car of the driver whose attention behavior "
                   "you just observed, how safe would you feel? (rate from 1 to 5)")
QUESTION_HUMAN = "Would you say the observed attention behavior comes from a human driver?"
SAFETY_LABELS = {1: "1 (not safe at all)", 2: "2", 3: "3", 4: "4", 5: "5 (completely safe)"}
#: Largest request body accepted (bytes).
MAX_BODY_BYTES = 16 * 1024
#: Columns of the answers export, in order.
EXPORT_COLUMNS = ("participant", "participant_id", "trial", "clip_id", "source", "acting", "run",
                  "driver", "landscape", "time_of_day", "weather", "kept_resolution", "safety",
                  "human", "response_ms", "answered_at", "completed")
ADMIN_TOKEN_ENV = "QUESTIONNAIRE_ADMIN_TOKEN"

_ID = r"^[A-Za-z0-9_-]{1,64}$"
_CLIP_FILE = re.compile(r"^(?P<clip>[A-Za-z0-9_-]{1,64})\.webm$")


class ConsentIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    consent: Annotated[bool, Field(strict=True)]


class AnswerIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    participant_id: Annotated[str, Field(strict=True, pattern=_ID)]
    trial: Annotated[int, Field(strict=True, ge=0, le=CLIPS_PER_PARTICIPANT - 1)]
    clip_id: Annotated[str, Field(strict=True, pattern=_ID)]
    safety: Annotated[int, Field(strict=True, ge=1, le=5)]
    human: Annotated[bool, Field(strict=True)]
    response_ms: Annotated[int | None, Field(strict=True, ge=0, le=86_400_000)] = None


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


def _error(status: int, message: str) -> HTTPException:
    return HTTPException(status_code=status, detail=message)


def load_clips(stimuli_dir: Path) -> list[dict]:
    """The manifest's clips (checked by :func:`dreyeve.foveation.stimuli.read_manifest`)."""
    from dreyeve.foveation.stimuli import read_manifest

    table = read_manifest(stimuli_dir)
    rows = []
    for row in table.to_dict("records"):
        rows.append({c: (bool(row[c]) if c == "acting" else
                         int(row[c]) if c in ("run", "start", "frames") else
                         float(row[c]) if c == "kept_resolution" else str(row[c]))
                     for c in CLIP_COLUMNS})
    return rows


def check_front_end() -> None:
    """Raise naming the fix when the jsPsych packages are not installed."""
    missing = [p for p in VENDOR_PACKAGES if not (NODE_MODULES / p / "dist").is_dir()]
    if missing:
        raise RuntimeError(
            f"{NODE_MODULES}: missing {', '.join(missing)}; install the front end with "
            f"`make web-env` (npm ci in apps/questionnaire)")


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


def create_app(stimuli_dir: str | os.PathLike[str], database_url: str, *, admin_token: str,
               clips_per_participant: int = CLIPS_PER_PARTICIPANT,
               seed: int | None = None) -> FastAPI:
    """The questionnaire app for one stimulus folder and one database.

    Args:
        stimuli_dir: a complete stimulus set (``manifest.csv`` and its clips).
        database_url: SQLAlchemy URL (``sqlite:///path.sqlite``, ``postgresql+psycopg://...``).
        admin_token: the token of the admin page and the export.
        seed: seed of the assignment's tie-breaks (None: the system's entropy).
    """
    if not admin_token:
        raise ValueError("an admin token is required")
    if not 1 <= clips_per_participant <= CLIPS_PER_PARTICIPANT:
        raise ValueError(f"clips_per_participant must be in 1..{CLIPS_PER_PARTICIPANT}")
    check_front_end()
    stimuli = Path(stimuli_dir).resolve()
    clips = load_clips(stimuli)
    clip_files = {row["clip_id"]: stimuli / row["file"] for row in clips}
    engine = make_engine(database_url)
    sessions = initialise(engine, clips)
    assigner = Assigner(clips, clips_per_participant, seed)

    @contextlib.asynccontextmanager
    async def lifespan(_app: FastAPI):
        yield
        engine.dispose()  # SQLite checkpoints its write-ahead log as the last connection closes

    app = FastAPI(title="DR(eye)VE perceptual experiment", docs_url=None, redoc_url=None,
                  openapi_url=None, lifespan=lifespan)
    app.state.engine = engine

    @app.exception_handler(HTTPException)
    async def _http_error(_request: Request, exc: HTTPException) -> JSONResponse:
        return JSONResponse({"error": str(exc.detail)}, status_code=exc.status_code,
                            headers=getattr(exc, "headers", None))

    @app.exception_handler(RequestValidationError)
    async def _invalid(_request: Request, exc: RequestValidationError) -> JSONResponse:
        parts = []
        for err in exc.errors():
            if err.get("type") == "json_invalid":
                parts.append("the body is not valid JSON")
                continue
            where = ".".join(str(p) for p in err.get("loc", ()) if p != "body") or "body"
            parts.append(f"{where}: {err.get('msg', 'invalid')}")
        return JSONResponse({"error": "; ".join(parts) or "invalid request"}, status_code=422)

    @app.middleware("http")
    async def _limits(request: Request, call_next):
        length = request.headers.get("content-length")
        if length is not None and (not length.isdigit() or int(length) > MAX_BODY_BYTES):
            return JSONResponse({"error": f"request body over {MAX_BODY_BYTES} bytes"},
                                status_code=413)
        response = await call_next(request)
        if request.url.path.startswith(("/api/", "/admin")):
            response.headers["Cache-Control"] = "no-store"
        return response

    def participant_of(session, public_id: str) -> Participant:
        if not re.match(_ID, public_id or ""):
            raise _error(404, "unknown participant")
        p = session.execute(select(Participant).where(Participant.public_id == public_id)
                            ).scalar_one_or_none()
        if p is None:
            raise _error(404, "unknown participant")
        return p

    def clip_urls(session, p: Participant) -> list[dict]:
        rows = session.execute(select(Assignment).where(Assignment.participant == p.id)
                               .order_by(Assignment.trial)).scalars().all()
        return [{"trial": a.trial, "clip_id": a.clip_id, "url": f"/clips/{a.clip_id}.webm"}
                for a in rows]

    @app.get("/api/health")
    def health() -> dict:
        return {"status": "ok", "clips": len(clips)}

    @app.get("/api/config")
    def config() -> dict:
        return {"clips_per_participant": clips_per_participant,
                "question_safety": QUESTION_SAFETY, "question_human": QUESTION_HUMAN,
                "safety_labels": [SAFETY_LABELS[k] for k in sorted(SAFETY_LABELS)]}

    @app.post("/api/participants", status_code=201)
    def new_participant(body: ConsentIn) -> dict:
        if body.consent is not True:
            raise _error(400, "consent is required to take part; nothing was stored")
        with sessions.begin() as session:
            session.execute(select(Meta).where(Meta.key == "assignment").with_for_update()
                            ).scalar_one()
            counts = dict(session.execute(select(Assignment.clip_id, func.count())
                                          .group_by(Assignment.clip_id)).all())
            p = Participant(public_id=secrets.token_urlsafe(12), created_at=_now())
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
                    "answered": sorted(answered), "completion_code": p.completion_code}

    def same(a: Answer, body: AnswerIn) -> bool:
        return (a.clip_id, a.safety, bool(a.human)) == (body.clip_id, body.safety, body.human)

    @app.post("/api/answers", status_code=201)
    def answer(body: AnswerIn, response: Response) -> dict:
        try:
            with sessions.begin() as session:
                p = participant_of(session, body.participant_id)
                if p.completed_at is not None:
                    raise _error(409, "this participant has completed the questionnaire")
                a = session.get(Assignment, (p.id, body.trial))
                if a is None:
                    raise _error(400, f"trial {body.trial} is not one of this participant's")
                if a.clip_id != body.clip_id:
                    raise _error(400, f"trial {body.trial} shows clip {a.clip_id}, not "
                                      f"{body.clip_id}")
                existing = session.get(Answer, (p.id, body.trial))
                if existing is not None:
                    if same(existing, body):
                        response.status_code = 200
                        return {"stored": False, "trial": body.trial}
                    raise _error(409, f"trial {body.trial} was already answered differently")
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
                        if n_answered < n_assigned:
                            raise _error(409, f"{n_assigned - n_answered} of {n_assigned} "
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
            rows.append({"participant": p.id, "participant_id": p.public_id, "trial": a.trial,
                         "clip_id": a.clip_id, "source": c.source, "acting": c.acting,
                         "run": c.run, "driver": c.driver, "landscape": c.landscape,
                         "time_of_day": c.time_of_day, "weather": c.weather,
                         "kept_resolution": c.kept_resolution, "safety": a.safety,
                         "human": bool(a.human), "response_ms": a.response_ms,
                         "answered_at": a.answered_at.isoformat(),
                         "completed": p.completion_code is not None})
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
        token = html.escape(_token_of(request) or "")
        rows = "".join(f"<tr><td>{html.escape(s)}</td><td>{'acting' if a else 'non-acting'}"
                       f"</td><td>{n}</td><td>{k}</td></tr>" for s, a, n, k in per_source)
        return (f"<!doctype html><html><head><meta charset='utf-8'><title>Questionnaire admin"
                f"</title></head><body><h1>DR(eye)VE questionnaire</h1>"
                f"<p>{len(clips)} clips; {n_part} participants, {n_done} completed.</p>"
                f"<table border='1'><tr><th>source</th><th>clips</th>"
                f"<th>assignments</th><th>answers</th></tr>{rows}</table>"
                f"<p><a href='/admin/export.csv?token={token}'>Export every answer (CSV)</a>"
                f"</p></body></html>")

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon() -> Response:
        return Response(status_code=204)

    @app.get("/", response_class=HTMLResponse)
    def index() -> FileResponse:
        return FileResponse(STATIC_DIR / "index.html", media_type="text/html")

    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")
    for package in VENDOR_PACKAGES:
        app.mount(f"/vendor/{package}", StaticFiles(directory=NODE_MODULES / package),
                  name=package)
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
    args = ap.parse_args(argv)

    from dreyeve import paths

    folder = Path(args.stimuli) if args.stimuli else profile_stimuli(args.profile)
    url = args.database_url or (
        f"sqlite:///{paths.DATA_DIR / 'questionnaire' / (args.profile or folder.name)}.sqlite")
    if url.startswith("sqlite:///"):
        Path(url.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
    token = args.admin_token or secrets.token_urlsafe(16)
    try:
        app = create_app(folder, url, admin_token=token,
                         clips_per_participant=args.clips_per_participant, seed=args.seed)
    except (RuntimeError, ValueError, FileNotFoundError) as exc:
        sys.exit(f"questionnaire: {exc}")
    sock = socket.socket(socket.AF_INET6 if ":" in args.host else socket.AF_INET)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind((args.host, args.port))
    sock.listen(128)
    host, port = sock.getsockname()[:2]
    base = f"http://{host}:{port}"
    print(f"questionnaire: {len(app.routes)} routes, stimuli {folder}, database {url}",
          flush=True)
    print(f"listening on {base}/  (admin: {base}/admin?token={token})", flush=True)
    config = uvicorn.Config(app, log_level="warning", access_log=False)
    uvicorn.Server(config).run(sockets=[sock])


if __name__ == "__main__":
    main()
