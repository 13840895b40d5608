"""The questionnaire's database (SQLAlchemy): SQLite by default, any SQLAlchemy URL
(``postgresql+psycopg://user@host/db``) otherwise.

Tables:

* ``meta``: the stimulus set the database belongs to (``stimulus_set``, a hash of its manifest)
  and the row that serialises assignments (``assignment``, locked ``FOR UPDATE``).
* ``clips``: the stimulus manifest, copied in at start-up.
* ``participants``: ``id`` (the order of arrival), ``public_id`` (the anonymous id the browser
  holds), ``created_at``, ``completed_at``, ``completion_code``.
* ``assignments``: the clips each participant watches, ``(participant, trial)`` unique.
* ``answers``: one row per ``(participant, trial)``: ``safety`` (1-5, checked by the database
  too), ``human`` (yes/no), ``response_ms``, ``answered_at``.
* ``plays``: every play event the page reports, in order of arrival: ``kind`` (``start``, ``end``
  or ``error``), ``at_s`` (the server's clock when it arrived, seconds since the epoch) and, for
  an ``error``, ``detail`` (what the browser said about the clip that failed to load).
* ``views``: one row per ``(participant, trial)`` whose clip the server saw played to its end: a
  start and an end event at least the clip's duration apart (less a tolerance), with no other
  clip of the participant started in between; ``started_s``, ``ended_s`` (epoch seconds).

Times are stored in UTC; SQLite returns them without an offset, so readers attach UTC
(:func:`as_utc`).

Every request runs in one transaction. On SQLite a transaction starts with ``BEGIN IMMEDIATE``
(the database's write lock), so concurrent requests are serialised; the file runs in WAL mode.
On PostgreSQL assignments lock the ``meta`` row and a duplicate answer is caught by the primary
key.
"""

from __future__ import annotations

import datetime as dt
import hashlib

from sqlalchemy import (
    Boolean,
    CheckConstraint,
    DateTime,
    Float,
    ForeignKey,
    Integer,
    String,
    UniqueConstraint,
    create_engine,
    event,
)
from sqlalchemy.engine import Engine
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, sessionmaker

#: Columns of the stimulus manifest the database keeps for each clip.
CLIP_COLUMNS = ("clip_id", "run", "start", "frames", "source", "acting", "driver", "landscape",
                "time_of_day", "weather", "kept_resolution", "file")


class Base(DeclarativeBase):
    pass


class Meta(Base):
    __tablename__ = "meta"
    key: Mapped[str] = mapped_column(String(64), primary_key=True)
    value: Mapped[str] = mapped_column(String(256))


class Clip(Base):
    __tablename__ = "clips"
    clip_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    run: Mapped[int] = mapped_column(Integer)
    start: Mapped[int] = mapped_column(Integer)
    frames: Mapped[int] = mapped_column(Integer)
    source: Mapped[str] = mapped_column(String(32))
    acting: Mapped[bool] = mapped_column(Boolean)
    driver: Mapped[str] = mapped_column(String(16))
    landscape: Mapped[str] = mapped_column(String(32))
    time_of_day: Mapped[str] = mapped_column(String(32))
    weather: Mapped[str] = mapped_column(String(32))
    kept_resolution: Mapped[float] = mapped_column(Float)
    file: Mapped[str] = mapped_column(String(128))


class Participant(Base):
    __tablename__ = "participants"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    public_id: Mapped[str] = mapped_column(String(64), unique=True, index=True)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True))
    completed_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True),
                                                             nullable=True)
    completion_code: Mapped[str | None] = mapped_column(String(32), unique=True, nullable=True)


class Assignment(Base):
    __tablename__ = "assignments"
    participant: Mapped[int] = mapped_column(ForeignKey("participants.id"), primary_key=True)
    trial: Mapped[int] = mapped_column(Integer, primary_key=True)
    clip_id: Mapped[str] = mapped_column(ForeignKey("clips.clip_id"), index=True)
    __table_args__ = (UniqueConstraint("participant", "clip_id"),
                      CheckConstraint("trial >= 0", name="trial_non_negative"))


class Play(Base):
    __tablename__ = "plays"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    participant: Mapped[int] = mapped_column(ForeignKey("participants.id"), index=True)
    trial: Mapped[int] = mapped_column(Integer)
    kind: Mapped[str] = mapped_column(String(8))
    at_s: Mapped[float] = mapped_column(Float)
    detail: Mapped[str | None] = mapped_column(String(300), nullable=True)
    __table_args__ = (CheckConstraint("kind IN ('start', 'end', 'error')", name="play_kind"),)


class View(Base):
    __tablename__ = "views"
    participant: Mapped[int] = mapped_column(ForeignKey("participants.id"), primary_key=True)
    trial: Mapped[int] = mapped_column(Integer, primary_key=True)
    started_s: Mapped[float] = mapped_column(Float)
    ended_s: Mapped[float] = mapped_column(Float)


class Answer(Base):
    __tablename__ = "answers"
    participant: Mapped[int] = mapped_column(ForeignKey("participants.id"), primary_key=True)
    trial: Mapped[int] = mapped_column(Integer, primary_key=True)
    clip_id: Mapped[str] = mapped_column(ForeignKey("clips.clip_id"))
    safety: Mapped[int] = mapped_column(Integer)
    human: Mapped[bool] = mapped_column(Boolean)
    response_ms: Mapped[int | None] = mapped_column(Integer, nullable=True)
    answered_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True))
    __table_args__ = (CheckConstraint("safety BETWEEN 1 AND 5", name="safety_1_to_5"),)


def as_utc(moment: dt.datetime) -> dt.datetime:
    """``moment`` with its UTC offset (SQLite hands stored UTC times back without one)."""
    return moment.replace(tzinfo=dt.UTC) if moment.tzinfo is None else moment.astimezone(dt.UTC)


def make_engine(url: str) -> Engine:
    """An engine for ``url``; SQLite gets WAL, foreign keys, a busy timeout and
    ``BEGIN IMMEDIATE`` transactions (SQLAlchemy's recipe for pysqlite's transactions)."""
    if url.startswith("sqlite"):
        engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 60})

        @event.listens_for(engine, "connect")
        def _connect(dbapi_connection, _record) -> None:
            dbapi_connection.isolation_level = None  # we issue BEGIN ourselves
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.execute("PRAGMA busy_timeout=60000")
            cursor.close()

        @event.listens_for(engine, "begin")
        def _begin(connection) -> None:
            connection.exec_driver_sql("BEGIN IMMEDIATE")

        return engine
    return create_engine(url, pool_pre_ping=True, pool_size=10, max_overflow=20)


def manifest_digest(rows: list[dict]) -> str:
    """A short hash of the manifest rows the database was made for."""
    digest = hashlib.sha256()
    for row in sorted(rows, key=lambda r: r["clip_id"]):
        digest.update(repr(tuple(row[c] for c in CLIP_COLUMNS)).encode())
    return digest.hexdigest()[:16]


def initialise(engine: Engine, clips: list[dict]) -> sessionmaker:
    """Create the tables, copy the manifest's clips in (first start) or check that the database
    belongs to this stimulus set (later starts); returns the session factory.

    Raises:
        RuntimeError: the database was made for another stimulus set.
    """
    Base.metadata.create_all(engine)
    sessions = sessionmaker(engine, expire_on_commit=False)
    digest = manifest_digest(clips)
    with sessions.begin() as session:
        known = session.get(Meta, "stimulus_set")
        if known is None:
            session.add(Meta(key="stimulus_set", value=digest))
            session.add(Meta(key="assignment", value="0"))
            for row in clips:
                session.add(Clip(**{c: row[c] for c in CLIP_COLUMNS}))
        elif known.value != digest:
            raise RuntimeError(
                f"{engine.url}: this database holds the answers of another stimulus set "
                f"({known.value}, not {digest}); give another --database-url")
    return sessions
