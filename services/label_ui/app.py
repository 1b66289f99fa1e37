"""The labelling page's web application (FastAPI): the page, its script, and a small JSON API.

    GET  /                     the labelling page          GET  /agreement        the agreement page
    GET  /api/session          dataset, pairs, progress    GET  /api/agreement    session_agreement()
    GET  /api/next?annotator=  the pair to show, its two segments as scenes, the annotator's progress
    POST /api/answer           {annotator, kind: label|skip|undo, pair, choice: left|right|equal}

An answer is acknowledged only once it is in the event log on disk (``LabelSession.answer``).
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any, Literal

from fastapi import FastAPI, HTTPException, Query
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel

from services.label_ui.agreement import session_agreement
from services.label_ui.session import LabelSession
from splc_domain.preferences.annotation import check_annotator

STATIC = Path(str(resources.files("services.label_ui") / "static"))


class AnswerIn(BaseModel):
    annotator: str
    kind: Literal["label", "skip", "undo"]
    pair: int | None = None
    choice: Literal["left", "right", "equal"] | None = None


def create_app(session: LabelSession) -> FastAPI:
    app = FastAPI(title="splc label-ui", docs_url=None, redoc_url=None, openapi_url=None)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/")
    def page() -> FileResponse:
        return FileResponse(STATIC / "index.html")

    @app.get("/agreement")
    def agreement_page() -> FileResponse:
        return FileResponse(STATIC / "agreement.html")

    @app.get("/api/session")
    def summary() -> dict[str, Any]:
        return session.summary()

    @app.get("/api/next")
    def next_pair(annotator: str = Query(...)) -> dict[str, Any]:
        try:
            name = check_annotator(annotator)
        except ValueError as exc:
            raise HTTPException(400, str(exc)) from None
        out = session.next_for(name)
        if out["pair"] is not None:
            out["scene"] = session.scene(out["pair"])
        return out

    @app.post("/api/answer")
    def answer(body: AnswerIn) -> dict[str, Any]:
        try:
            return session.answer(body.model_dump(exclude_none=True))
        except ValueError as exc:
            raise HTTPException(409 if "already answered" in str(exc) else 400, str(exc)) from None

    @app.get("/api/agreement")
    def agreement() -> dict[str, Any]:
        return session_agreement(session.out)

    return app
