"""The OpenAPI document is the whole truth: what an operation may answer, and what it accepts.

Walked operation by operation, from the document the service serves:

- each declares the statuses the shared machinery can answer it with (key, role, rate limit, cross-site
  writes, media type, unreadable bodies, sizes, slow clients, the database), each error with ErrorBody;
- provoking those statuses (no key, a viewer's key, another site's Origin, a text body, bytes that are
  not UTF-8, oversized headers and bodies, ids out of range and unknown) gets them, and each is declared;
- every value a request carries is bounded in the document (numbers by minimum and maximum, strings by a
  length, enum or format, arrays by a length), in JSON Schema's own words;
- for every bound the document states (minimum, maximum, lengths, patterns, enums, consts), a value just
  inside and one just outside: what the document allows is not refused for that field, except by the
  rules listed in SEMANTIC, which no schema can state; what it forbids is refused 422 naming the field.
  The document decides which is which (jsonschema against the whole request), not this file.
"""

from __future__ import annotations

import copy
import re
import warnings
from collections.abc import Iterator
from typing import Any
from urllib.parse import quote

import jsonschema
import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient

from api.app import create_app
from api.services.training import TrainingPool
from api.settings import Settings

KEY = "contract-admin-key-0123456789"
ADMIN = {"X-API-Key": KEY}
UNSAFE = {"post", "put", "patch", "delete"}
MAX_EPISODES = 50  # WAREHOUSE_MAX_TRAINING_EPISODES here: the document states the limit in force

# A value the document allows may still be refused 422 by a rule about what is stored, naming one of these
# fields: (operation, field changed) -> (fields the refusal may name, the rule).
SEMANTIC: dict[tuple[str, str], tuple[set[str], str]] = {
    ("POST /tasks", "desk"): ({"desk"}, "a desk is one of the fleet's layout's, numbered 0 to n-1"),
    ("POST /tasks", "goal"): ({"goal"}, "a goal is one of the fleet's layout's, numbered 0 to n-1"),
    ("POST /fleets", "robots"): ({"robots"}, "robots fit the layout's robot start cells ('R')"),
    ("POST /fleets", "humans"): ({"humans"}, "humans fit the layout's human start cells ('H')"),
    ("POST /fleets", "policy_id"): ({"layout_id"}, "with a policy, layout_id is the layout it was trained on"),
    ("POST /training-runs", "robots"): ({"robots"}, "robots fit the layout's robot start cells ('R')"),
    ("POST /training-runs", "humans"): ({"humans"}, "humans fit the layout's human start cells ('H')"),
    ("POST /layouts", "text"): ({"text"}, "the text parses as a layout of at most WAREHOUSE_MAX_LAYOUT_CELLS cells"),
    ("POST /policies", "layout_id"): ({"layout_id"}, "layout_id is the layout the policy was trained on"),
    ("GET /tasks", "cursor"): ({"cursor"}, "a cursor is one this service issued"),
}
# A value the document forbids through a rule over several fields: the refusal names the field the rule
# is about. (operation, field changed) -> fields the refusal may name.
COUPLED: dict[tuple[str, str], set[str]] = {
    ("POST /fleets", "planner"): {"policy_id"},  # planner 'qtable' needs a policy
    ("POST /training-runs", "strategy"): {"episodes"},  # a strategy fixes its number of stages
}


def _operations(spec: dict[str, Any]) -> Iterator[tuple[str, str, dict[str, Any]]]:
    for path, item in spec["paths"].items():
        for method, operation in item.items():
            if method in ("get", "put", "post", "delete", "patch"):
                yield method, path, operation


@pytest.fixture(scope="module")
def spec() -> dict[str, Any]:
    settings = Settings(database_url="sqlite:///unused.db", api_key=KEY, max_training_episodes=MAX_EPISODES)
    document: dict[str, Any] = create_app(settings).openapi()
    return document


def _resolve(spec: dict[str, Any], schema: dict[str, Any]) -> dict[str, Any]:
    while "$ref" in schema:
        name = schema["$ref"].rsplit("/", 1)[-1]
        schema = spec["components"]["schemas"][name]
    return schema


def _body_schema(spec: dict[str, Any], operation: dict[str, Any]) -> tuple[str, dict[str, Any]] | None:
    content = operation.get("requestBody", {}).get("content", {})
    for media_type, entry in content.items():
        return media_type, _resolve(spec, entry["schema"])
    return None


def _branches(spec: dict[str, Any], schema: dict[str, Any]) -> list[dict[str, Any]]:
    schema = _resolve(spec, schema)
    return [_resolve(spec, b) for b in schema.get("anyOf", [schema]) if b.get("type") != "null"]


# ---------------------------------------------------------------- what is declared
def test_every_operation_declares_the_statuses_the_service_can_answer(spec: dict[str, Any]) -> None:
    missing = []
    for method, path, operation in _operations(spec):
        expected = {408, 413, 503}
        if operation.get("security"):
            expected |= {401, 403, 429}
        if method in UNSAFE:
            expected |= {403, 415}
        if "requestBody" in operation:
            expected |= {400, 422}
        parameters = operation.get("parameters", [])
        if parameters:
            expected.add(422)
        if any(p["in"] == "path" for p in parameters):
            expected.add(404)
        declared = {int(code) for code in operation["responses"]}
        if expected - declared:
            missing.append(f"{method.upper()} {path}: {sorted(expected - declared)}")
        for code, response in operation["responses"].items():
            if int(code) >= 400:
                schema = response.get("content", {}).get("application/json", {}).get("schema", {})
                # ErrorBody, or an operation's own error body of the same shape (POST /tasks/batch's per-item errors)
                body = _resolve(spec, schema)
                assert schema.get("$ref", "").endswith("/ErrorBody") or (
                    {"detail", "field"} <= set(body.get("properties", {})) and "detail" in body.get("required", [])
                ), (method, path, code, response)
            if code in ("429", "503"):
                assert "Retry-After" in response.get("headers", {}), (method, path, code)
    assert not missing, missing


def _request_values(spec: dict[str, Any]) -> Iterator[tuple[str, str, dict[str, Any]]]:
    """(operation, value name, schema) of every parameter and request body field (array items included)."""
    for method, path, operation in _operations(spec):
        label = f"{method.upper()} {path}"
        for parameter in operation.get("parameters", []):
            yield label, parameter["name"], parameter["schema"]
        body = _body_schema(spec, operation)
        if body is not None:
            for name, schema in body[1].get("properties", {}).items():
                yield label, name, schema


def test_every_request_value_is_bounded_in_json_schema_words(spec: dict[str, Any]) -> None:
    unbounded = []

    def check(label: str, name: str, schema: dict[str, Any]) -> None:
        for branch in _branches(spec, schema):
            kind = branch.get("type")
            if "const" in branch or "enum" in branch:
                continue
            number_unbounded = kind in ("integer", "number") and not ("minimum" in branch and "maximum" in branch)
            text_unbounded = kind == "string" and "maxLength" not in branch and branch.get("format") not in ("binary", "date-time")
            if number_unbounded or text_unbounded:
                unbounded.append(f"{label} {name}: {branch}")
            elif kind == "array":
                if "maxItems" not in branch:
                    unbounded.append(f"{label} {name}: {branch}")
                check(label, f"{name}[]", branch["items"])

    for label, name, schema in _request_values(spec):
        check(label, name, schema)
    assert not unbounded, unbounded

    # pydantic writes a bound it cannot place as `ge`/`le`: JSON Schema has no such words, so it would state nothing.
    foreign = []

    def walk(node: Any, where: str) -> None:
        if isinstance(node, dict):
            if where.endswith("/properties"):  # the keys of `properties` are field names, not keywords
                for key, value in node.items():
                    walk(value, f"{where}/{key}")
                return
            foreign.extend(f"{where}/{k}" for k in node if k in ("ge", "le", "gt", "lt", "min_length", "max_length", "multiple_of"))
            for key, value in node.items():
                walk(value, f"{where}/{key}")
        elif isinstance(node, list):
            for i, value in enumerate(node):
                walk(value, f"{where}/{i}")

    walk(spec["components"], "#/components")
    walk(spec["paths"], "#/paths")
    assert not foreign, foreign


# ---------------------------------------------------------------- a service to ask
@pytest.fixture
def service(db_url: str, monkeypatch: pytest.MonkeyPatch, policy_bytes: bytes, small_layout_text: str) -> Iterator[dict[str, Any]]:
    """A keyed service with a layout, a policy, two stopped fleets, a task and a queued training run.

    Training runs are queued but not run (what is accepted is the question here, not what training
    does), and fleets are created with a slow tick rate and stopped, so that the test stays quick.
    """
    monkeypatch.setattr(TrainingPool, "submit", lambda self, run_id: None)
    settings = Settings(database_url=db_url, tick_rate_hz=0.0, environment="test", lease_seconds=2.0, api_key=KEY,
                        max_training_episodes=MAX_EPISODES)
    with TestClient(create_app(settings)) as client:
        policy = client.post("/policies", files={"file": ("p.npz", policy_bytes)}, headers=ADMIN)
        assert policy.status_code == 201, policy.text
        layout = client.post("/layouts", json={"text": small_layout_text}, headers=ADMIN)
        assert layout.status_code == 201, layout.text
        fleets = []
        for _ in range(2):  # the first is the one an id of 1 names (it may be started or deleted); tasks go to the second
            fleet = client.post("/fleets", json={"planner": "baseline", "layout_id": layout.json()["id"], "robots": 1,
                                                 "humans": 0, "tick_rate_hz": 0.1}, headers=ADMIN)
            assert fleet.status_code == 201, fleet.text
            assert client.post(f"/fleets/{fleet.json()['id']}/stop", headers=ADMIN).status_code == 200
            fleets.append(fleet.json()["id"])
        task = client.post("/tasks", json={"fleet_id": fleets[1], "desk": 0, "goal": 0}, headers=ADMIN)
        assert task.status_code == 201, task.text
        run = client.post("/training-runs", json={"strategy": "rl", "episodes": [1]}, headers=ADMIN)
        assert run.status_code == 202, run.text
        viewer = client.post("/keys", json={"name": "contract-viewer", "role": "viewer"}, headers=ADMIN)
        assert viewer.status_code == 201, viewer.text
        yield {
            "client": client, "settings": settings, "policy_bytes": policy_bytes, "small_layout_text": small_layout_text,
            "viewer": {"X-API-Key": viewer.json()["token"]},
            "ids": {"fleet_id": fleets[1], "task_id": task.json()["id"], "layout_id": layout.json()["id"],
                    "policy_id": policy.json()["id"], "run_id": run.json()["id"], "name": "nobody"},
        }
        client.post(f"/fleets/{fleets[0]}/stop", headers=ADMIN)


def _url(path: str, values: dict[str, Any]) -> str:
    return re.sub(r"\{([^}]+)\}", lambda m: quote(str(values[m[1]]), safe=""), path)


def _named(response: Any) -> set[str]:
    body = response.json()
    return {body.get("field") or ""} | {e["field"] for e in body.get("errors") or []}


def test_provoked_statuses_are_the_declared_ones(spec: dict[str, Any], service: dict[str, Any]) -> None:
    client: TestClient = service["client"]
    ids = service["ids"]
    seen: dict[str, set[int]] = {}
    undeclared = []

    def ask(method: str, path: str, operation: dict[str, Any], expected: int, **request: Any) -> None:
        label = f"{method.upper()} {path}"
        headers = {**ADMIN, **request.pop("headers", {})}
        if request.pop("no_key", False):
            headers.pop("X-API-Key")
        response = client.request(method, _url(path, request.pop("values", ids)), headers=headers, **request)
        assert response.status_code == expected, (label, expected, response.status_code, response.text[:300])
        assert response.json()["detail"], (label, response.text)
        seen.setdefault(label, set()).add(response.status_code)
        if str(response.status_code) not in operation["responses"]:
            undeclared.append(f"{label}: {response.status_code}")

    for method, path, operation in _operations(spec):
        body = _body_schema(spec, operation)
        if operation.get("security"):
            ask(method, path, operation, 401, no_key=True)
            if method in UNSAFE or path.startswith("/keys"):
                ask(method, path, operation, 403, headers=service["viewer"])
        ask(method, path, operation, 413, headers={"X-Padding": "x" * service["settings"].max_header_bytes})
        if method in UNSAFE:
            ask(method, path, operation, 403, headers={"Origin": "https://elsewhere.example"})
            ask(method, path, operation, 415, content=b"desk=0", headers={"Content-Type": "text/plain"})
            if path != "/policies":  # its own, larger limit (WAREHOUSE_MAX_UPLOAD_BYTES) is tested in test_hostile_input
                ask(method, path, operation, 413, content=b"{}",
                    headers={"Content-Type": "application/json", "Content-Length": str(service["settings"].max_body_bytes + 1)})
        if body is not None:
            media_type = body[0]
            if media_type == "application/json":
                ask(method, path, operation, 400, content=b'{"name": "\xff\xfe"}', headers={"Content-Type": media_type})
            else:
                ask(method, path, operation, 400, content=b"--b\r\nno headers, no end",
                    headers={"Content-Type": f"{media_type}; boundary=b"})
        for parameter in operation.get("parameters", []):
            if parameter["in"] == "path" and parameter["name"] != "name":
                ask(method, path, operation, 422, values={**ids, parameter["name"]: 0})
                ask(method, path, operation, 404, values={**ids, parameter["name"]: 2**31 - 1})
            elif parameter["in"] == "path":
                ask(method, path, operation, 422, values={**ids, "name": "-not-a-name"})
                ask(method, path, operation, 404, values={**ids, "name": "nobody"})
    assert not undeclared, undeclared
    assert len(seen) == sum(1 for _ in _operations(spec))


# ---------------------------------------------------------------- boundaries
_FILLERS = ("a", "0", ",", ".")
_BAD_TEXT = ("\x00", "-x", "!")


def _filled(pattern: str | None, n: int) -> str | None:
    for filler in _FILLERS:
        value = filler * n
        if pattern is None or re.search(pattern, value):
            return value
    return None


def _candidates(spec: dict[str, Any], schema: dict[str, Any], where: str) -> list[Any]:
    """Values just inside and just outside each bound `schema` states (which is which, the document decides)."""
    out: list[Any] = []
    for branch in _branches(spec, schema):
        kind = branch.get("type")
        if "const" in branch:
            out.append(branch["const"])
        if "enum" in branch:
            out += [*branch["enum"], f"not-{branch['enum'][0]}"]
        if kind in ("integer", "number"):
            step = 1 if kind == "integer" else 0.01
            for bound, sign in (("minimum", -1), ("maximum", 1)):
                if bound in branch:
                    value = int(branch[bound]) if kind == "integer" else branch[bound]
                    out += [value, round(value + sign * step, 6)]
        elif kind == "string" and "enum" not in branch:
            pattern = branch.get("pattern")
            for bound, delta in (("maxLength", 1), ("minLength", -1)):
                if bound in branch:
                    n = int(branch[bound])
                    out += [v for v in (_filled(pattern, n), _filled(pattern, n + delta)) if v is not None]
            if pattern is not None and where != "header":  # a header cannot carry a NUL
                out += [next(t for t in _BAD_TEXT if not re.search(pattern, t))]
            if branch.get("format") == "date-time":
                out += ["2024-01-01T00:00:00Z", "2024-01-01T00:00:00", "yesterday"]
        elif kind == "array":
            items = _candidates(spec, branch["items"], where)
            out += [[item] for item in items]
            first = items[0] if items else None
            for bound, delta in (("maxItems", 1), ("minItems", -1)):
                if bound in branch and first is not None:
                    n = int(branch[bound])
                    out += [[first] * n, [first] * (n + delta)]
    if where == "path":  # an empty path segment is another URL, not this operation
        out = [v for v in out if v != ""]
    return out


_RFC3339 = re.compile(r"^\d{4}-\d\d-\d\d[Tt ]\d\d:\d\d:\d\d(\.\d+)?([Zz]|[+-]\d\d:\d\d)$")
_FORMATS = jsonschema.FormatChecker(formats=())
_FORMATS.checks("date-time")(lambda value: not isinstance(value, str) or bool(_RFC3339.match(value)))


def _allows(spec: dict[str, Any], schema: dict[str, Any], value: Any) -> bool:
    validator = jsonschema.Draft202012Validator({**schema, "components": spec["components"]}, format_checker=_FORMATS)
    return bool(validator.is_valid(value))


def _bases(service: dict[str, Any]) -> dict[str, dict[str, Any]]:
    ids = service["ids"]
    return {
        "POST /tasks": {"json": {"fleet_id": ids["fleet_id"], "desk": 0, "goal": 0, "priority": 0}},
        "POST /tasks/batch": {"json": {"tasks": [{"fleet_id": ids["fleet_id"], "desk": 0, "goal": 0, "priority": 0}]}},
        "POST /layouts": {"json": {"text": service["small_layout_text"], "name": "small"}},
        "POST /policies": {"data": {}, "files": {"file": ("p.npz", service["policy_bytes"])}},
        "POST /training-runs": {"json": {"layout_id": ids["layout_id"], "strategy": "rl", "episodes": [1], "seed": 0,
                                         "robots": 1, "humans": 0}},
        "POST /fleets": {"json": {"planner": "baseline", "layout_id": ids["layout_id"], "robots": 1, "humans": 0,
                                  "tick_rate_hz": 0.1, "seed": 0}},
        "POST /keys": {"json": {"name": "contract-boundary", "role": "viewer"}},
    }


def _clean_up(client: TestClient, label: str, response: Any) -> None:
    """Undo what an accepted request made, so that each case starts from the same service."""
    if label == "POST /fleets":
        fleet_id = response.json()["id"]
        client.post(f"/fleets/{fleet_id}/stop", headers=ADMIN)
        assert client.delete(f"/fleets/{fleet_id}", headers=ADMIN).status_code == 204
    elif label == "POST /fleets/{fleet_id}/start":
        client.post(f"/fleets/{response.json()['id']}/stop", headers=ADMIN)
    elif label == "POST /keys":
        assert client.delete(f"/keys/{response.json()['name']}", headers=ADMIN).status_code == 204
    elif label == "POST /training-runs":
        client.post(f"/training-runs/{response.json()['id']}/cancel", headers=ADMIN)


def test_each_stated_bound_is_the_one_the_service_enforces(spec: dict[str, Any], service: dict[str, Any]) -> None:
    client: TestClient = service["client"]
    bases = _bases(service)
    wrong = []
    cases = 0
    for method, path, operation in _operations(spec):
        label = f"{method.upper()} {path}"
        body = _body_schema(spec, operation)
        if body is not None:
            assert label in bases, f"{label}: add a well-formed request to _bases"
        base = bases.get(label, {})
        values: list[tuple[str, str, dict[str, Any]]] = [(p["in"], p["name"], p["schema"]) for p in operation.get("parameters", [])]
        if body is not None:
            values += [("body", name, schema) for name, schema in body[1].get("properties", {}).items()
                       if schema.get("format") != "binary"]
        for where, name, schema in values:
            for value in _candidates(spec, schema, where):
                request = copy.deepcopy(base)
                path_values = dict(service["ids"])
                request.setdefault("headers", {}).update(ADMIN)
                if where == "body" and body is not None:
                    fields = request["json" if "json" in request else "data"]
                    fields[name] = value
                    files = {k: "(the file)" for k, v in body[1].get("properties", {}).items() if v.get("format") == "binary"}
                    allowed = _allows(spec, body[1], {**files, **fields})
                    if "data" in request:  # a form carries text
                        fields[name] = str(value)
                else:
                    allowed = _allows(spec, schema, value)
                    if where == "path":
                        path_values[name] = value
                    elif where == "query":
                        request["params"] = {name: value}
                    else:
                        request["headers"][name] = str(value)
                response = client.request(method, _url(path, path_values), **request)
                cases += 1
                status, shown = response.status_code, f"{label} {where} {name}={str(value)[:40]!r}"
                if allowed:
                    named = _named(response) if status == 422 else set()
                    semantic = SEMANTIC.get((label, name), (set(), ""))[0]
                    if not (status < 300 or status in (404, 409, 429) or (status == 422 and named <= semantic)):
                        wrong.append(f"{shown}: allowed by the document, answered {status} {response.text[:200]}")
                    if status < 300:
                        _clean_up(client, label, response)
                elif status != 422 or not any(f == name or f.startswith(f"{name}.") or f in COUPLED.get((label, name), set())
                                               for f in _named(response)):
                    wrong.append(f"{shown}: forbidden by the document, answered {status} {response.text[:200]}")
                    if status < 300:
                        _clean_up(client, label, response)
    print(f"\n{cases} boundary requests, {len(wrong)} answered against the document")
    assert not wrong, "\n".join(wrong)
    assert cases > 150, cases  # every operation's bounds were tried


def test_the_fleet_status_enum_is_the_one_the_service_writes(spec: dict[str, Any]) -> None:
    from api.services.fleets import FLEET_STATUSES

    status = _resolve(spec, spec["components"]["schemas"]["FleetOut"]["properties"]["status"])
    assert tuple(status["enum"]) == FLEET_STATUSES
