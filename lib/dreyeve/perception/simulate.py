"""Simulated participants: where no people take part (the synthetic profiles), answers come from
a stated response model with known effects, given through the questionnaire server's HTTP API
exactly as the browser gives them (consent, the server's five clips, each played to its end
with the play events the page sends, one answer per clip, the completion code).

**Response model** (:class:`ResponseModel`). A participant watching a clip of map source ``s``
that does (``a = 1``) or does not (``a = 0``) contain acting frames, recorded by driver ``d``:

* safety: a latent ``y* = b_s + b_acting a + b_{s,acting} a + u_p + v_d + e``, ``e`` standard
  logistic, ``u_p ~ N(0, participant_sd^2)`` per participant, ``v_d ~ N(0, driver_sd^2)`` per
  driver; the score is ``1 + #{cutpoints < y*}`` (1-5). Ground truth is the reference
  (``b_G = 0``): a cumulative-logit model, the one :func:`dreyeve.perception.analysis.
  ordinal_regression` fits (without the random effects, so its estimates are slightly pulled
  towards 0 when ``participant_sd > 0``).
* "human driver?": yes with probability ``sigmoid(h_0 + h_s + h_safety (score - 3))``, ``h_G = 0``:
  a logistic model that :func:`dreyeve.perception.analysis.human_answer_regression` fits.

The participant "sees" a clip's source, acting and driver by looking it up in the stimulus
manifest: the model stands for what a person would perceive. Draws come from one generator per
participant (seeded by ``(seed, index)``) and one for the drivers, so a simulation is
deterministic however its HTTP requests interleave, once participants register in order.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from ..foveation.stimuli import CENTRAL_BASELINE, GROUND_TRUTH, PREDICTION, SOURCES
from ..study import cache
from ..study.atomic import file_sha256
from ..study.pickle_codec import PICKLE_CODEC
from ..study.progress import progress_bar
from .analysis import SCORES


@dataclass(frozen=True)
class ResponseModel:
    """How simulated participants answer (module docstring); latent effects on the logit scale.

    Attributes:
        prediction, central_baseline: safety effect of the source in non-acting clips,
            relative to ground truth.
        acting: safety effect of acting frames on ground-truth clips.
        prediction_acting, central_baseline_acting: the extra effect of acting for each source.
        cutpoints: the four increasing thresholds between scores 1|2, 2|3, 3|4, 4|5.
        participant_sd, driver_sd: standard deviations of the participant and driver effects.
        human_intercept: log-odds of answering "human" for a ground-truth clip scored 3.
        human_prediction, human_central_baseline: their change for the machine maps.
        human_safety: change of the log-odds per safety point.
    """

    prediction: float = 0.8
    central_baseline: float = 0.6
    acting: float = -0.3
    prediction_acting: float = 0.0
    central_baseline_acting: float = -1.2
    cutpoints: tuple[float, float, float, float] = (-2.0, -0.7, 0.5, 1.8)
    participant_sd: float = 0.5
    driver_sd: float = 0.0
    human_intercept: float = 0.2
    human_prediction: float = -0.5
    human_central_baseline: float = -0.5
    human_safety: float = 0.5

    def __post_init__(self) -> None:
        c = np.asarray(self.cutpoints, dtype=np.float64)
        if c.shape != (len(SCORES) - 1,) or not np.all(np.diff(c) > 0):
            raise ValueError(f"cutpoints must be {len(SCORES) - 1} increasing numbers, "
                             f"got {self.cutpoints!r}")
        if self.participant_sd < 0 or self.driver_sd < 0:
            raise ValueError("participant_sd and driver_sd must be >= 0")

    def safety_effects(self) -> dict[str, float]:
        """The safety coefficients, named as :func:`~dreyeve.perception.analysis.
        ordinal_regression` names its estimates."""
        return {PREDICTION: self.prediction, CENTRAL_BASELINE: self.central_baseline,
                "acting": self.acting, f"{PREDICTION}:acting": self.prediction_acting,
                f"{CENTRAL_BASELINE}:acting": self.central_baseline_acting}

    def human_effects(self) -> dict[str, float]:
        """The "human?" coefficients, named as :func:`~dreyeve.perception.analysis.
        human_answer_regression` names its estimates."""
        return {"intercept": self.human_intercept, PREDICTION: self.human_prediction,
                CENTRAL_BASELINE: self.human_central_baseline, "safety": self.human_safety}

    def table(self) -> pd.DataFrame:
        """Every setting of the model as a two-column table (``setting, value``)."""
        return pd.DataFrame([(k, v if not isinstance(v, tuple) else ", ".join(map(str, v)))
                             for k, v in asdict(self).items()], columns=["setting", "value"])

    def latent_mean(self, source: str, acting: bool) -> float:
        """``b_s + (b_acting + b_{s,acting}) a`` of a clip (no random effects)."""
        if source not in SOURCES:
            raise ValueError(f"unknown source {source!r}")
        e = self.safety_effects()
        mean = 0.0 if source == GROUND_TRUTH else e[source]
        if acting:
            mean += e["acting"] + (0.0 if source == GROUND_TRUTH else e[f"{source}:acting"])
        return mean

    def score(self, latent: float) -> int:
        """The safety score of a latent value."""
        return 1 + int(np.searchsorted(np.asarray(self.cutpoints), latent, side="left"))

    def human_probability(self, source: str, score: int) -> float:
        h = self.human_effects()
        z = h["intercept"] + (0.0 if source == GROUND_TRUTH else h[source]) \
            + h["safety"] * (score - 3)
        return 1.0 / (1.0 + math.exp(-z))


def driver_effects(model: ResponseModel, drivers: Sequence[str], seed: int) -> dict[str, float]:
    """One effect per driver (sorted by name), N(0, driver_sd^2)."""
    rng = np.random.default_rng([seed, 1_000_003])
    names = sorted(set(drivers))
    return dict(zip(names, (rng.normal(0.0, model.driver_sd, len(names)) if model.driver_sd
                            else np.zeros(len(names))).tolist(), strict=True))


def answer_clip(model: ResponseModel, clip: dict, participant_effect: float,
                driver_effect: float, rng: np.random.Generator) -> tuple[int, bool]:
    """One participant's (safety, human) answer to one clip (a manifest row)."""
    latent = (model.latent_mean(clip["source"], bool(clip["acting"])) + participant_effect
              + driver_effect + rng.logistic())
    score = model.score(latent)
    human = bool(rng.random() < model.human_probability(clip["source"], score))
    return score, human


@dataclass
class SimulatedParticipant:
    """One simulated participant: its index, its draws, and what it sent."""

    index: int
    participant_id: str = ""
    clips: list | None = None
    answers: list | None = None
    completion_code: str = ""


def _check(response, what: str) -> dict:
    if response.status_code >= 400:
        raise RuntimeError(f"{what}: HTTP {response.status_code}: {response.text[:300]}")
    return response.json()


def register(client, index: int) -> SimulatedParticipant:
    """Consent and get the server's clips (one request)."""
    body = _check(client.post("/api/participants", json={"consent": True}),
                  f"participant {index}: registration")
    return SimulatedParticipant(index, body["participant_id"], body["clips"])


def watch_clip(client, participant: SimulatedParticipant, item: dict) -> None:
    """Play one clip as the page plays it: a ``start`` play event, the clip's duration
    (``item["duration_s"]``, seconds, from the server's clip list) of watching, an ``end``
    event; the server must then count the clip as watched."""
    event = {"participant_id": participant.participant_id, "trial": item["trial"],
             "clip_id": item["clip_id"]}
    what = f"participant {participant.index}, trial {item['trial']}"
    _check(client.post("/api/plays", json={**event, "event": "start"}), f"{what}: play start")
    time.sleep(float(item["duration_s"]))
    ended = _check(client.post("/api/plays", json={**event, "event": "end"}), f"{what}: play end")
    if not ended.get("watched"):
        raise RuntimeError(f"{what}: the server did not count the clip as watched: {ended}")


def take_part(client, participant: SimulatedParticipant, manifest: dict[str, dict],
              model: ResponseModel, drivers: dict[str, float], seed: int, *,
              resend_share: float = 0.0) -> SimulatedParticipant:
    """Watch (:func:`watch_clip`) and answer every clip of a registered participant, then ask
    for the completion code. A participant takes at least the sum of its clips' durations.

    Args:
        manifest: clip id -> manifest row (source, acting, driver).
        drivers: driver -> effect (:func:`driver_effects`).
        resend_share: share of answers sent twice (a replay, as a browser retry would); the
            server must store them once.
    """
    rng = np.random.default_rng([seed, participant.index])
    u = rng.normal(0.0, model.participant_sd) if model.participant_sd else 0.0
    answers = []
    for item in participant.clips:
        clip = manifest[item["clip_id"]]
        watch_clip(client, participant, item)
        safety, human = answer_clip(model, clip, u, drivers.get(clip["driver"], 0.0), rng)
        payload = {"participant_id": participant.participant_id, "trial": item["trial"],
                   "clip_id": item["clip_id"], "safety": safety, "human": human,
                   "response_ms": int(rng.integers(2_000, 15_000))}
        for _ in range(2 if rng.random() < resend_share else 1):
            _check(client.post("/api/answers", json=payload),
                   f"participant {participant.index}, trial {item['trial']}")
        answers.append(payload)
    participant.answers = answers
    participant.completion_code = _check(
        client.post(f"/api/participants/{participant.participant_id}/complete"),
        f"participant {participant.index}: completion")["completion_code"]
    return participant


def run_participants(base_url: str, manifest: pd.DataFrame, model: ResponseModel, n: int, *,
                     seed: int = 0, concurrency: int = 8, resend_share: float = 0.05,
                     timeout_s: float = 30.0, progress: bool = True) -> pd.DataFrame:
    """``n`` simulated participants take the questionnaire at ``base_url``: they register in
    order, then watch and answer ``concurrency`` at a time, each on its own HTTP connection (the
    wall time is about ``n / concurrency`` times the five clips' durations). The server must
    let one address register ``n`` participants (:class:`QuestionnaireServer` lifts its
    per-client limit).

    Returns:
        What they sent, one row per answer: ``participant`` (index), ``participant_id``,
        ``trial, clip_id, safety, human, completion_code``.
    """
    import httpx

    rows = {r["clip_id"]: r for r in manifest.to_dict("records")}
    drivers = driver_effects(model, [r["driver"] for r in rows.values()], seed)
    limits = httpx.Limits(max_connections=max(1, concurrency))
    with httpx.Client(base_url=base_url, timeout=timeout_s, limits=limits) as client:
        people = [register(client, i) for i in range(n)]

        def one(p: SimulatedParticipant) -> SimulatedParticipant:
            return take_part(client, p, rows, model, drivers, seed, resend_share=resend_share)

        bar = progress_bar(total=n, desc="simulated participants", enabled=progress)
        with ThreadPoolExecutor(max_workers=max(1, concurrency)) as pool:
            done = []
            for p in pool.map(one, people):
                done.append(p)
                bar.update()
        bar.close()
    out = [{"participant": p.index, "participant_id": p.participant_id, "trial": a["trial"],
            "clip_id": a["clip_id"], "safety": a["safety"], "human": a["human"],
            "completion_code": p.completion_code} for p in done for a in p.answers]
    return pd.DataFrame(out, columns=["participant", "participant_id", "trial", "clip_id",
                                      "safety", "human", "completion_code"])


# --------------------------------------------------------------------------------------------
# a whole simulated session, cached

#: The questionnaire server's own files: they key :func:`simulated_answers`'s cache with this
#: module's code, so an edited server or response model simulates again.
SERVER_FILES = ("apps/questionnaire/server.py", "apps/questionnaire/database.py")
#: Cached sessions: a dict of two DataFrames, pickled.
SESSION_CODEC = PICKLE_CODEC


def session_key(manifest: pd.DataFrame, model: ResponseModel, n: int, *, seed: int,
                resend_share: float) -> str:
    """The cache key of a simulated session: the stimulus manifest (every column), the response
    model, ``n``, ``seed``, ``resend_share``, this module's code and the server's files. The
    concurrency is not in it: the answers do not depend on how the requests interleave (module
    docstring), only the wall time does."""
    from .. import paths

    server = {name: file_sha256(paths.REPO_ROOT / name) for name in SERVER_FILES}
    table = pd.util.hash_pandas_object(manifest, index=False).to_numpy()
    return cache.make_key(code=[__name__], manifest=cache.array_digest(table),
                          manifest_columns=list(map(str, manifest.columns)),
                          model=asdict(model), n=int(n), seed=int(seed),
                          resend_share=float(resend_share), server=server)


def simulated_answers(stimuli, manifest: pd.DataFrame, model: ResponseModel, n: int, *,
                      database, seed: int = 0, concurrency: int = 8,
                      resend_share: float = 0.05, progress: bool = True,
                      ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``n`` simulated participants answer the questionnaire server (:func:`run_participants`
    against a :class:`QuestionnaireServer` on ``stimuli``, a stimulus folder, and a fresh SQLite
    file ``database``), or, when this session was simulated before with the same inputs
    (:func:`session_key`), what it gave then, from ``data/cache/perception/sessions``.

    Returns:
        ``(answers, sent)``: the server's export (:meth:`QuestionnaireServer.export`) and what
        the participants sent (:func:`run_participants`).
    """
    import secrets
    from pathlib import Path

    def compute() -> dict[str, pd.DataFrame]:
        path = Path(database)
        path.parent.mkdir(parents=True, exist_ok=True)
        for suffix in ("", "-wal", "-shm"):
            path.with_name(path.name + suffix).unlink(missing_ok=True)
        with QuestionnaireServer(stimuli, f"sqlite:///{path}",
                                 admin_token=secrets.token_urlsafe(16), seed=seed) as server:
            sent = run_participants(server.base_url, manifest, model, n, seed=seed,
                                    concurrency=concurrency, resend_share=resend_share,
                                    progress=progress)
            return {"answers": server.export(), "sent": sent}

    key = session_key(manifest, model, n, seed=seed, resend_share=resend_share)
    session = cache.cached_value("perception/sessions", key, compute, codec=SESSION_CODEC,
                                 check=_session_check)
    return session["answers"], session["sent"]


def _session_check(value) -> str | None:
    if not (isinstance(value, dict) and set(value) == {"answers", "sent"}
            and all(isinstance(v, pd.DataFrame) for v in value.values())):
        return "is not a dict of the two tables answers and sent"
    return None


# --------------------------------------------------------------------------------------------
# the server, started for a simulation

#: The questionnaire server's script (a web app outside the package).
SERVER_SCRIPT = "apps/questionnaire/server.py"


class QuestionnaireServer:
    """The questionnaire server (``apps/questionnaire/server.py``) in a child process on a free
    loopback port, for as long as the ``with`` block lasts.

    Args:
        stimuli: a stimulus folder; ``database_url``: its database (SQLAlchemy URL).
        admin_token: the token of ``/admin``; ``seed``: the assignment's tie-breaks.
        registration_limit: the server's ``--registration-limit`` (``"COUNT/SECONDS"``);
            ``"off"`` by default, as every simulated participant registers from 127.0.0.1;
            None: the server's own default.
        startup_s: how long to wait for the server to answer.
    Attributes:
        base_url: ``http://127.0.0.1:<port>`` once started.
    """

    def __init__(self, stimuli, database_url: str, *, admin_token: str, seed: int | None = None,
                 registration_limit: str | None = "off", startup_s: float = 60.0,
                 extra_args: Sequence[str] = ()):
        from .. import paths

        self.script = paths.REPO_ROOT / SERVER_SCRIPT
        self.args = ["--stimuli", str(stimuli), "--database-url", database_url,
                     "--host", "127.0.0.1", "--port", "0",
                     # one argument: a token may start with "-" (token_urlsafe draws one in 64)
                     f"--admin-token={admin_token}",
                     *(["--seed", str(seed)] if seed is not None else []),
                     *(["--registration-limit", registration_limit]
                       if registration_limit is not None else []), *extra_args]
        self.admin_token = admin_token
        self.startup_s = startup_s
        self.process = None
        self.base_url = ""
        self.log: list[str] = []

    def __enter__(self) -> QuestionnaireServer:
        import subprocess
        import sys
        import threading
        import time

        import httpx

        self.process = subprocess.Popen([sys.executable, str(self.script), *self.args],
                                        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                        text=True, bufsize=1)
        found = threading.Event()

        def read() -> None:
            for line in self.process.stdout:
                self.log.append(line.rstrip())
                if line.startswith("listening on ") and not found.is_set():
                    self.base_url = line.split()[2].rstrip("/")
                    found.set()

        threading.Thread(target=read, daemon=True).start()
        deadline = time.monotonic() + self.startup_s
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                time.sleep(0.2)  # let the reader collect the last lines
                self.close()
                raise RuntimeError(f"the questionnaire server exited ({self.process.returncode})"
                                   f":\n" + "\n".join(self.log[-20:]))
            if found.is_set():
                try:
                    if httpx.get(f"{self.base_url}/api/health", timeout=2).status_code == 200:
                        return self
                except httpx.HTTPError:
                    pass
            time.sleep(0.1)
        self.close()
        raise RuntimeError(f"the questionnaire server did not answer within {self.startup_s} s:"
                           f"\n" + "\n".join(self.log[-20:]))

    def close(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except Exception:
                self.process.kill()
                self.process.wait()

    def __exit__(self, *exc) -> None:
        self.close()

    def export(self) -> pd.DataFrame:
        """The server's answers export (``/admin/export.csv``), as read by
        :func:`dreyeve.perception.analysis.read_export`."""
        import io

        import httpx

        from .analysis import read_export

        r = httpx.get(f"{self.base_url}/admin/export.csv",
                      headers={"Authorization": f"Bearer {self.admin_token}"}, timeout=60)
        if r.status_code != 200:
            raise RuntimeError(f"export: HTTP {r.status_code}: {r.text[:300]}")
        return read_export(io.StringIO(r.text), name=f"{self.base_url}/admin/export.csv")
