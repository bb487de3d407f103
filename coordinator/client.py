"""The one client of the coordinator's REST API and event stream (httpx and httpx-sse).

    client = Client("http://127.0.0.1:8080", token="...")
    job = client.submit(JobSpec(islands=3, population=40, generations=8))
    for event in client.events(job["id"]):        # resumes by itself with Last-Event-ID
        print(event.event, event.data)
    client.wait(job["id"])["best"]

The CLI, the experiments and `islandgp run` all use it. Errors are `ClientError`, one
line: `HTTP 422: islands: ...` or `cannot reach http://...: ...`.
"""

from __future__ import annotations

import io
import json
import time
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
from httpx_sse import SSEError, connect_sse
from pydantic import BaseModel

from islandgp.common.errors import IslandGPError
from islandgp.wire.status import JOB_TERMINAL


class ClientError(IslandGPError):
    """The coordinator could not be reached or refused a request (the message says why)."""

    def __init__(self, message: str, status: int | None = None):
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class Event:
    """One event of a job's stream: `event` is generation, migration, island,
    assignment or status; `data` its decoded JSON; `id` the resume cursor."""

    event: str
    data: Any
    id: str


def _detail(resp: httpx.Response) -> str:
    try:
        detail = resp.json().get("detail")
    except (ValueError, AttributeError):
        detail = resp.text
    if isinstance(detail, list):
        detail = "; ".join(
            f"{'.'.join(str(x) for x in d.get('loc', []) if x != 'body')}: {d.get('msg')}"
            for d in detail
        )
    return f"HTTP {resp.status_code}: {detail}"


class Client:
    """A coordinator at `url`; `token` is sent on every call (closed reads need it too)."""

    def __init__(self, url: str, token: str | None = None, timeout: float = 30.0):
        self.url = url.rstrip("/")
        self.token = token
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.http = httpx.Client(base_url=self.url, headers=headers, timeout=timeout)

    def close(self) -> None:
        self.http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- plumbing ---------------------------------------------------------------------

    def request(self, method: str, path: str, **kw: Any) -> httpx.Response:
        try:
            resp = self.http.request(method, path, **kw)
        except httpx.HTTPError as exc:
            raise ClientError(f"cannot reach {self.url}: {exc}") from None
        if resp.status_code >= 400:
            raise ClientError(_detail(resp), resp.status_code)
        return resp

    def get_json(self, path: str, **params: Any) -> Any:
        params = {k: v for k, v in params.items() if v is not None}
        return self.request("GET", path, params=params).json()

    # --- the API ----------------------------------------------------------------------

    def health(self) -> dict:
        return self.get_json("/health")

    def submit(self, spec: BaseModel | dict) -> dict:
        """Submit a job spec; returns the job document (its `id` among the rest)."""
        body = (
            spec.model_dump(mode="json", exclude_unset=True)
            if isinstance(spec, BaseModel)
            else spec
        )
        return self.request("POST", "/api/v1/jobs", json=body).json()

    def jobs(self, status: str | None = None, limit: int = 50, offset: int = 0) -> dict:
        return self.get_json("/api/v1/jobs", status=status, limit=limit, offset=offset)

    def job(self, job_id: str) -> dict:
        return self.get_json(f"/api/v1/jobs/{job_id}")

    def cancel(self, job_id: str) -> dict:
        return self.request("POST", f"/api/v1/jobs/{job_id}/cancel").json()

    def generations(
        self, job_id: str, island: int | None = None, since: int | None = None, limit: int = 100_000
    ) -> list[dict]:
        return self.get_json(
            f"/api/v1/jobs/{job_id}/generations", island=island, since=since, limit=limit
        )

    def migrations(self, job_id: str) -> list[dict]:
        return self.get_json(f"/api/v1/jobs/{job_id}/migrations")

    def best(self, job_id: str) -> dict:
        return self.get_json(f"/api/v1/jobs/{job_id}/best")

    def render(self, job_id: str, room: str | None = None, fmt: str = "png") -> bytes:
        params = {"format": fmt, **({"room": room} if room else {})}
        return self.request("GET", f"/api/v1/jobs/{job_id}/best/render", params=params).content

    def workers(self) -> dict:
        return self.get_json("/api/v1/workers")

    def export(self, job_id: str) -> bytes:
        """The job's run folder as a zip (see `fetch`)."""
        return self.request("GET", f"/api/v1/jobs/{job_id}/export").content

    def fetch(self, job_id: str, out: str | Path) -> Path:
        """Unpack the job's run folder into `out` (created if needed): the same files as
        `islandgp evolve --islands` writes. Returns `out`."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        root = out.resolve()
        with zipfile.ZipFile(io.BytesIO(self.export(job_id))) as zf:
            for name in zf.namelist():
                target = (root / name).resolve()
                if not target.is_relative_to(root):
                    raise ClientError(f"export of {job_id} names a path outside the folder: {name}")
            zf.extractall(root)
        return out

    def wait(self, job_id: str, timeout: float | None = None, poll: float = 1.0) -> dict:
        """Poll until the job ends; returns its final document."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            job = self.job(job_id)
            if job["status"] in JOB_TERMINAL:
                return job
            if deadline is not None and time.monotonic() > deadline:
                raise ClientError(f"job {job_id} is still {job['status']} after {timeout} s")
            time.sleep(poll)

    def events(
        self, job_id: str, last_event_id: str | None = None, reconnect: float | None = 1.0
    ) -> Iterator[Event]:
        """The job's events as they come, until the stream ends after the job ends. With
        `reconnect`, a dropped connection (a coordinator restart) is resumed from the last
        event seen after that many seconds; keep-alive comments are never events."""
        cursor = last_event_id
        while True:
            headers = {"Last-Event-ID": cursor} if cursor else {}
            try:
                with connect_sse(
                    self.http, "GET", f"/api/v1/jobs/{job_id}/events", headers=headers, timeout=None
                ) as source:
                    if source.response.status_code >= 400:
                        source.response.read()
                        raise ClientError(_detail(source.response), source.response.status_code)
                    for sse in source.iter_sse():
                        if sse.id:
                            cursor = sse.id
                        if not sse.event or not sse.data:
                            continue
                        yield Event(sse.event, json.loads(sse.data), sse.id)
                return  # the server ended the stream: the job is over
            except (httpx.HTTPError, SSEError) as exc:
                if reconnect is None:
                    raise ClientError(f"event stream of {job_id} broke: {exc}") from None
                time.sleep(reconnect)
