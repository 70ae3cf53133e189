"""``etamp submit``: submit a job to a running ``etamp serve``, follow it with a progress bar,
print the result.

    etamp submit transport --bodies 2 --seed 3 [--k 50] [--budget 60] [--stop first] [--out plan.json]

``--seed`` picks the scene instance of the family; ``--search-seed`` seeds the search. The exit status is
0 when the job succeeded, 1 when it failed or was cancelled, 2 when the service is unreachable or rejects
the job (the messages name the flag to fix).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from domains.scene import FAMILIES
from services import strict_json
from services.errors import CliError

DEFAULT_URL = "http://127.0.0.1:8000"
# request field -> the flag that sets it, to point at the flag in the service's 422 messages
FLAG_OF = {
    "k": "--k",
    "budget_s": "--budget",
    "stop": "--stop",
    "seed": "--search-seed",
    "in_flight": "--in-flight",
    "bodies": "--bodies",
    "scene": "--scene",
    "task.seed": "--seed",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("family", choices=FAMILIES, help="task family")
    parser.add_argument("--bodies", type=int, help="number of bodies (transport, cook)")
    parser.add_argument("--seed", type=int, help="scene instance of the family (default 0)")
    parser.add_argument(
        "--scene", type=Path, help="custom: a JSON file with the scene (GET /tasks has its schema)"
    )
    parser.add_argument("--k", type=int, help="number of top-k skeletons (default 50)")
    parser.add_argument("--budget", type=float, help="time budget of the job in seconds (default 60)")
    parser.add_argument(
        "--stop", choices=("first", "budget"), help="stop at the first plan or use the whole budget"
    )
    parser.add_argument("--search-seed", type=int, help="seed of the search (default 0)")
    parser.add_argument("--in-flight", type=int, help="playouts in flight (default: sized to the workers)")
    parser.add_argument(
        "--url", default=os.environ.get("ETAMP_URL", DEFAULT_URL), help=f"service URL (default {DEFAULT_URL})"
    )
    parser.add_argument(
        "--token-file",
        type=Path,
        metavar="FILE",
        help="file holding the service's API token (or set ETAMP_TOKEN); needed when the service has one",
    )
    parser.add_argument("--no-follow", action="store_true", help="submit, print the job id and return")
    parser.add_argument("--out", type=Path, help="write the plan to this file when the job succeeds")
    parser.add_argument(
        "--view",
        action="store_true",
        help="watch the job live in the native Rerun viewer (its live stream, links.live); "
        "the command ends when the job has ended and the viewer is closed",
    )
    parser.add_argument(
        "--viewer",
        metavar="CMD",
        help="the viewer command for --view (default: the rerun-sdk wheel's rerun), e.g. "
        "'rerun --memory-limit 2GB'",
    )


def build_request(args: argparse.Namespace) -> dict[str, Any]:
    task: dict[str, Any] = {"family": args.family}
    if args.family == "custom":
        if args.scene is None:
            raise CliError("custom needs --scene FILE (a JSON scene; GET /tasks has its schema)")
        try:
            task["scene"] = strict_json.loads(args.scene.read_bytes())
        except OSError as exc:
            raise CliError(f"cannot read --scene {args.scene}: {exc.strerror or exc}") from None
        except strict_json.JsonInputError as exc:
            where = ".".join(str(p) for p in exc.path)
            raise CliError(f"--scene {args.scene}: {where + ': ' if where else ''}{exc.message}") from None
        for flag, value in (("--bodies", args.bodies), ("--seed", args.seed)):
            if value is not None:
                raise CliError(f"{flag} does not apply to a custom scene")
    else:
        if args.scene is not None:
            raise CliError("--scene is only for the custom family")
        if args.bodies is not None:
            if args.family == "regrasp":
                raise CliError("regrasp has a fixed scene: drop --bodies")
            task["bodies"] = args.bodies
        if args.seed is not None:
            task["seed"] = args.seed
    body: dict[str, Any] = {"task": task}
    for key, value in (
        ("k", args.k),
        ("budget_s", args.budget),
        ("stop", args.stop),
        ("seed", args.search_seed),
        ("in_flight", args.in_flight),
    ):
        if value is not None:
            body[key] = value
    return body


def run(args: argparse.Namespace) -> int:
    import httpx

    if args.out is not None and not args.out.parent.is_dir():
        raise CliError(f"--out {args.out}: the directory {args.out.parent} does not exist")
    if args.view and args.no_follow:
        raise CliError(
            "--view follows the job to its end; drop --no-follow (or open links.live in a viewer yourself)"
        )
    if args.viewer is not None and not args.view:
        raise CliError("--viewer is the viewer command of --view; add --view")
    body = build_request(args)
    url = args.url.rstrip("/")
    headers = {"Authorization": f"Bearer {token}"} if (token := api_token(args.token_file)) else {}
    with httpx.Client(base_url=url, timeout=httpx.Timeout(10.0, read=30.0), headers=headers) as client:
        job_id, links = submit(client, url, body, with_links=True)
        if args.no_follow:
            print(f"job {job_id} queued: {url}/jobs/{job_id} (events: {url}/jobs/{job_id}/events)")
            return 0
        with contextlib.ExitStack() as stack:
            viewer = None
            if args.view:
                viewer = _open_viewer(stack, url, job_id, links, args.viewer)
            try:
                final = follow(client, url, job_id, budget_s=float(body.get("budget_s", 60.0)))
            except KeyboardInterrupt:
                print(
                    f"\nstopped following; the job goes on: {url}/jobs/{job_id} "
                    f"(cancel it with POST {url}/jobs/{job_id}/cancel)",
                    file=sys.stderr,
                )
                return 130
            code = report(client, url, final, args.out)
            if viewer is not None:
                viewer.wait()
            return code


def api_token(token_file: Path | None) -> str | None:
    """--token-file, else ETAMP_TOKEN, else none (a loopback service without a token needs none)."""
    if token_file is not None:
        try:
            token = token_file.read_text().strip()
        except OSError as exc:
            raise CliError(f"cannot read --token-file {token_file}: {exc.strerror or exc}") from None
        if not token:
            raise CliError(f"--token-file {token_file} is empty: put the service's token in it")
        return token
    return os.environ.get("ETAMP_TOKEN") or None


def _open_viewer(
    stack: contextlib.ExitStack, url: str, job_id: str, links: dict[str, Any], viewer: str | None
) -> Any:
    """The native viewer on the job's live stream,
    for the rest of ``stack`` (see services.recording.native)."""
    from services.recording.native import ViewerUnavailable, watch

    if not links.get("live"):
        raise CliError(
            f"job {job_id} has no live view: the service at {url} writes no recordings (--no-record)"
        )
    try:
        return stack.enter_context(watch(url + links["live"], viewer))
    except ViewerUnavailable as exc:
        raise CliError(str(exc)) from None


def submit(client: Any, url: str, body: dict[str, Any], *, with_links: bool = False) -> Any:
    """The new job's id (and, ``with_links``, its links: ``live`` among them)."""
    import httpx

    try:
        resp = client.post("/jobs", json=body)
    except httpx.TransportError as exc:
        raise CliError(
            f"cannot reach the service at {url} ({exc}); is `etamp serve` running there?"
        ) from None
    if resp.status_code == 202:
        created = resp.json()
        return (created["id"], created.get("links") or {}) if with_links else created["id"]
    raise CliError(rejection(resp))


def rejection(resp: Any) -> str:
    """The service's answer to a refused job as lines a person can act on."""
    try:
        payload = resp.json()
    except ValueError:
        return f"the service answered {resp.status_code}: {resp.text[:200]}"
    detail = payload.get("detail") if isinstance(payload, dict) else None
    if resp.status_code == 401:
        return f"the service refused the token: {detail} (give --token-file FILE or set ETAMP_TOKEN)"
    if resp.status_code == 422 and isinstance(detail, list):
        lines = [f"the service rejected the job ({len(detail)} problem(s)):"]
        for err in detail:
            lines.append(f"  {flag_for(err.get('loc', []))}: {err.get('msg')}")
        return "\n".join(lines)
    return f"the service answered {resp.status_code}: {detail or payload}"


def flag_for(loc: list[Any]) -> str:
    """['body', 'task', 'transport', 'bodies'] -> '--bodies (task.bodies)'."""
    parts = [str(p) for p in loc if p != "body"]
    if len(parts) >= 2 and parts[0] == "task" and parts[1] in FAMILIES:
        parts = ["task", *parts[2:]]
    field = ".".join(parts) or "body"
    flag = FLAG_OF.get(field) or FLAG_OF.get(parts[-1] if parts else "")
    return f"{flag} ({field})" if flag else field


def events(client: Any, job_id: str) -> Iterator[tuple[str, dict[str, Any]]]:
    """(event, data) pairs of the job's server-sent events, until the stream closes."""
    with client.stream("GET", f"/jobs/{job_id}/events", timeout=None) as resp:
        if resp.status_code != 200:
            raise CliError(f"cannot follow job {job_id}: {resp.status_code} {resp.read().decode()[:200]}")
        data: list[str]
        kind, data = "message", []
        for line in resp.iter_lines():
            if line == "":
                if data:
                    yield kind, json.loads("\n".join(data))
                kind, data = "message", []
            elif line.startswith(":"):
                continue  # keep-alive comment
            elif line.startswith("event:"):
                kind = line[6:].strip()
            elif line.startswith("data:"):
                data.append(line[5:].lstrip())


def follow(client: Any, url: str, job_id: str, *, budget_s: float) -> dict[str, Any]:
    """Show the job's progress until it ends; reconnect a few times if the stream breaks."""
    import httpx
    from rich.console import Console
    from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    console = Console(stderr=True)
    columns = (
        SpinnerColumn(),
        TextColumn("[bold]{task.description:<9}"),
        BarColumn(),
        TimeElapsedColumn(),
        TextColumn("{task.fields[stats]}"),
    )
    with Progress(*columns, console=console, transient=False) as bar:
        task = bar.add_task("queued", total=budget_s, stats="")
        for attempt in range(4):
            try:
                for kind, data in events(client, job_id):
                    if kind == "end":
                        _show_progress(bar, task, data.get("progress") or {}, budget_s)
                        bar.update(task, completed=budget_s, description=data.get("state", "end"))
                        return data
                    if kind == "snapshot":
                        bar.update(task, description=data.get("state", "queued"))
                        data = data.get("progress", {})
                    elif kind == "state":
                        bar.update(task, description=data.get("state", "running"))
                        continue
                    _show_progress(bar, task, data, budget_s)
            except httpx.TransportError as exc:
                if attempt == 3:
                    raise CliError(
                        f"lost the connection to {url} while following job {job_id}: {exc}"
                    ) from None
                time.sleep(1.0)
        raise CliError(f"the event stream of job {job_id} kept closing early; see {url}/jobs/{job_id}")


def _show_progress(bar: Any, task: Any, p: dict[str, Any], budget_s: float) -> None:
    parts = []
    for key, label in (
        ("skeletons_tried", "skel"),
        ("iterations", "iter"),
        ("tree_nodes", "nodes"),
        ("evaluations", "evals"),
        ("busy_workers", "busy"),
    ):
        if p.get(key) is not None:
            parts.append(f"{label} {p[key]}")
    if p.get("best_cost") is not None:
        parts.append(f"best cost {p['best_cost']:.3g}")
    update: dict[str, Any] = {"stats": "  ".join(parts)}
    if p.get("phase"):
        update["description"] = str(p["phase"])
    if isinstance(p.get("elapsed_s"), int | float):
        update["completed"] = min(float(p["elapsed_s"]), budget_s)
    bar.update(task, **update)


def report(client: Any, url: str, job: dict[str, Any], out: Path | None) -> int:
    state = job.get("state")
    job_id = job.get("id")
    elapsed = job.get("elapsed_s")
    took = f" in {elapsed:.1f} s" if isinstance(elapsed, int | float) else ""
    if state == "succeeded":
        result = job.get("result") or {}
        cost = result.get("cost")
        actions = result.get("actions")
        print(
            f"job {job_id} succeeded{took}: "
            f"cost {cost if cost is not None else '?'}, {actions if actions is not None else '?'} actions"
        )
        if job.get("warning"):
            print(f"warning: {job['warning']}")
    else:
        print(f"job {job_id} {state}{took}: {job.get('reason') or 'no reason given'}")
    links = job.get("links") or {}
    if links.get("plan"):
        print(f"plan:      {url}{links['plan']}")
    if links.get("recording"):
        print(f"recording: {url}{links['recording']}  (open with: rerun {url}{links['recording']})")
    if out is not None and links.get("plan"):
        plan = client.get(links["plan"])
        plan.raise_for_status()
        out.write_text(json.dumps(plan.json(), indent=2) + "\n")
        print(f"wrote the plan to {out}")
    elif out is not None:
        print(f"no plan to write to {out}", file=sys.stderr)
    return 0 if state == "succeeded" else 1
