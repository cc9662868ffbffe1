"""``/v1/tries`` (each key's own dashboard tries) and the lecturer's ``/v1/class/...``."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import Response

from ..auth import UNAUTHORIZED
from ..class_models import Challenge, ChallengeStatus, ClassTryPublic, TryIn, TryPublic
from ..class_store import ClassStore
from ..deps import OwnerDep
from ..ranking import class_csv, ranked, status_for
from ..roles import LecturerDep
from ..strict_json import StrictJsonRoute

__all__ = ["router"]

router = APIRouter(tags=["class"], route_class=StrictJsonRoute, responses=UNAUTHORIZED)
_LECTURER: dict[int | str, dict[str, Any]] = {
    403: {"description": "Not a lecturer key (or no key file, so no lecturer)."}
}


def _class(request: Request) -> ClassStore:
    return request.app.state.class_store


def _students_tries(request: Request) -> list[tuple[str, TryPublic]]:
    """Every (owner, try) but the lecturers': a lecturer's demo is not the class's work."""
    roster = request.app.state.roster
    return [
        pair
        for pair in _class(request).tries()
        if pair[0] not in roster or roster[pair[0]].role != "lecturer"
    ]


def _with_names(request: Request, pairs: list[tuple[str, TryPublic]]) -> list[ClassTryPublic]:
    roster = request.app.state.roster
    return [
        ClassTryPublic(
            **dict(entry), owner=owner, student=roster[owner].name if owner in roster else owner
        )
        for owner, entry in pairs
    ]


@router.post("/v1/tries", status_code=201, response_model=TryPublic)
def post_try(request: Request, body: TryIn, owner: OwnerDep) -> TryPublic:
    """Keep one finished try of this key (the dashboard sends each one)."""
    return _class(request).add_try(owner, body)


@router.get("/v1/tries", response_model=list[TryPublic])
def get_tries(request: Request, owner: OwnerDep) -> list[TryPublic]:
    """This key's tries, oldest first."""
    return [entry for _, entry in _class(request).tries(owner)]


@router.get("/v1/challenge", response_model=ChallengeStatus)
def get_challenge(request: Request, owner: OwnerDep) -> ChallengeStatus:
    """The challenge, the best value so far and this key's rank (no one's settings)."""
    return status_for(owner, _students_tries(request), _class(request).challenge())


@router.get("/v1/class/tries", response_model=list[ClassTryPublic], responses=_LECTURER)
def get_class_tries(request: Request, lecturer: LecturerDep) -> list[ClassTryPublic]:
    """Every student's tries with their name, oldest first (lecturer keys only)."""
    return _with_names(request, _students_tries(request))


@router.get(
    "/v1/class/tries.csv",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}}}, **_LECTURER},
)
def get_class_csv(request: Request, lecturer: LecturerDep) -> Response:
    """The class's tries as CSV, units in the header (lecturer keys only)."""
    body = class_csv(_with_names(request, _students_tries(request)))
    return Response(
        body,
        media_type="text/csv",
        headers={"Content-Disposition": 'attachment; filename="ddc-class-tries.csv"'},
    )


@router.put("/v1/class/challenge", response_model=Challenge, responses=_LECTURER)
def put_challenge(request: Request, body: Challenge, lecturer: LecturerDep) -> Challenge:
    """Set the challenge (lecturer keys only)."""
    _class(request).set_challenge(body)
    return body


@router.delete("/v1/class/challenge", status_code=204, responses=_LECTURER)
def delete_challenge(request: Request, lecturer: LecturerDep) -> Response:
    """Clear the challenge (lecturer keys only)."""
    _class(request).set_challenge(None)
    return Response(status_code=204)


@router.get("/v1/class/ranking", response_model=list[ClassTryPublic], responses=_LECTURER)
def get_ranking(request: Request, lecturer: LecturerDep) -> list[ClassTryPublic]:
    """The tries that meet the challenge, best first; empty without one (lecturer only)."""
    challenge = _class(request).challenge()
    return _with_names(request, ranked(_students_tries(request), challenge) if challenge else [])
