"""The REST contract, declared once by the service's schemas (api/schemas.py, published as OpenAPI),
checked against the typed results of the Python client (warehouse/client.py) field by field.

The client keeps its own pydantic models so that it needs neither FastAPI nor the service's
settings; this test is what keeps them the same contract: every field a response schema declares
is a field of the client's model, with the same type, and the client requires exactly the fields
every schema it decodes always sends. A field only some of those schemas send (a detail view's
extra, such as a layout's text) has a default in the client, None or an empty list.
"""

from __future__ import annotations

import datetime
import subprocess
import sys
import types
from typing import Any, Literal, Union, get_args, get_origin

import pytest
from pydantic import BaseModel

from api.app import create_app
from api.settings import Settings
from warehouse import client

# Each client model and the response schemas it decodes.
READS: dict[type[BaseModel], tuple[str, ...]] = {
    client.Health: ("Health",),
    client.Layout: ("LayoutOut", "LayoutDetail"),
    client.Policy: ("PolicyOut", "PolicyDetail"),
    client.TrainingRun: ("TrainingRunOut",),
    client.Robot: ("RobotOut",),
    client.FleetTotals: ("FleetTotals",),
    client.FleetRoute: ("FleetRoute",),
    client.Fleet: ("FleetOut", "FleetDetail"),
    client.TaskEvent: ("TaskEventOut",),
    client.Task: ("TaskOut", "TaskDetail"),
    client.TaskPage: ("TaskPage",),
    client.SubmittedTask: ("TaskBatchItemOut",),
    client.SubmittedBatch: ("TaskBatchOut",),
}
MODEL_OF = {schema: model for model, schemas in READS.items() for schema in schemas}
# Responses the Python client does not decode: API keys are managed with `warehouse keys`.
NOT_IN_CLIENT = {"KeyOut", "KeyCreated"}


@pytest.fixture(scope="module")
def spec(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    db = tmp_path_factory.mktemp("contract") / "contract.db"
    doc: dict[str, Any] = create_app(Settings(database_url=f"sqlite:///{db}", environment="test")).openapi()
    return doc


def _server_type(schema: dict[str, Any]) -> str:
    """A JSON schema as a canonical type name: int, str, datetime, list[...], tuple[...], a client model, ..."""
    if "$ref" in schema:
        name = schema["$ref"].rsplit("/", 1)[1]
        return f"model {MODEL_OF[name].__name__}" if name in MODEL_OF else f"schema {name}"
    if "anyOf" in schema:
        return " | ".join(sorted(_server_type(s) for s in schema["anyOf"]))
    kind = schema.get("type")
    if kind == "array":
        if "prefixItems" in schema:
            return "tuple[" + ", ".join(_server_type(s) for s in schema["prefixItems"]) + "]"
        return f"list[{_server_type(schema.get('items', {}))}]"
    if kind == "object":
        extra = schema.get("additionalProperties", {})
        return f"dict[str, {_server_type(extra if isinstance(extra, dict) else {})}]"
    if kind == "string":
        return "datetime" if schema.get("format") == "date-time" else "str"
    names = {"integer": "int", "number": "float", "boolean": "bool", "null": "None"}
    return names.get(kind, "any") if isinstance(kind, str) else "any"


def _client_type(annotation: Any) -> str:
    """A client field's annotation as the same canonical name."""
    origin, args = get_origin(annotation), get_args(annotation)
    if annotation is type(None):
        return "None"
    if annotation is Any:
        return "any"
    if origin in (Union, types.UnionType):
        return " | ".join(sorted(_client_type(a) for a in args))
    if origin is Literal:
        return _client_type(type(args[0]))
    if origin is list:
        return f"list[{_client_type(args[0])}]"
    if origin is tuple:
        return "tuple[" + ", ".join(_client_type(a) for a in args) + "]"
    if origin is dict:
        return f"dict[str, {_client_type(args[1])}]"
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return f"model {annotation.__name__}"
    simple = {int: "int", float: "float", str: "str", bool: "bool", datetime.datetime: "datetime"}
    return simple.get(annotation, repr(annotation))


def _always_sent(schema: dict[str, Any], name: str) -> bool:
    # A field with a default is serialised all the same; the schema just does not list it as required.
    return name in schema.get("required", ()) or "default" in schema["properties"][name]


def test_every_response_schema_is_decoded_by_a_client_model(spec: dict[str, Any]) -> None:
    responses: set[str] = set()
    for operations in spec["paths"].values():
        for op in operations.values():
            for code, answer in op.get("responses", {}).items():
                if not code.startswith("2"):
                    continue
                for content in answer.get("content", {}).values():
                    schema = content.get("schema", {})
                    ref = schema.get("$ref") or schema.get("items", {}).get("$ref")
                    if ref:
                        responses.add(ref.rsplit("/", 1)[1])
    missing = responses - set(MODEL_OF) - NOT_IN_CLIENT
    assert not missing, f"responses the client has no model for: {sorted(missing)}"
    for schema in MODEL_OF:
        assert schema in spec["components"]["schemas"], f"{schema}: not in the OpenAPI document"


@pytest.mark.parametrize("model", list(READS), ids=lambda m: m.__name__)
def test_client_model_matches_the_openapi_document(spec: dict[str, Any], model: type[BaseModel]) -> None:
    schemas = [spec["components"]["schemas"][name] for name in READS[model]]
    declared: dict[str, dict[str, Any]] = {}
    for schema in schemas:
        for name, prop in schema["properties"].items():
            declared.setdefault(name, prop)
    fields = model.model_fields
    problems: list[str] = []
    for name, prop in declared.items():
        if name not in fields:
            problems.append(f"{name}: in {'/'.join(READS[model])} but not in client.{model.__name__}")
            continue
        every = all(name in s["properties"] and _always_sent(s, name) for s in schemas)
        want, have = _server_type(prop), _client_type(fields[name].annotation)
        if not every and fields[name].default is None and "None" not in want.split(" | "):
            # Absent from some of the views: None stands for "this view does not send it".
            want = " | ".join(sorted([*want.split(" | "), "None"]))
        if want != have:
            problems.append(f"{name}: the service sends {want}, client.{model.__name__} reads {have}")
        if every != fields[name].is_required():
            problems.append(
                f"{name}: {'always' if every else 'not always'} sent by {'/'.join(READS[model])}, "
                f"but {'required' if fields[name].is_required() else 'optional'} in client.{model.__name__}"
            )
    for name in set(fields) - set(declared):
        problems.append(f"{name}: in client.{model.__name__} but in none of {'/'.join(READS[model])}")
    assert not problems, "\n".join(problems)


def test_the_canonical_names_tell_types_apart() -> None:
    # The comparison above is only as good as these names: different types must not look alike.
    assert _client_type(int) != _client_type(float) != _client_type(str)
    assert _client_type(int | None) == _server_type({"anyOf": [{"type": "integer"}, {"type": "null"}]})
    assert _client_type(int) != _server_type({"anyOf": [{"type": "integer"}, {"type": "null"}]})
    assert _client_type(tuple[int, int]) == _server_type(
        {"type": "array", "prefixItems": [{"type": "integer"}, {"type": "integer"}]}
    )
    assert _client_type(list[int]) != _client_type(tuple[int, int])
    assert _client_type(datetime.datetime) == _server_type({"type": "string", "format": "date-time"})
    assert _client_type(str) != _server_type({"type": "string", "format": "date-time"})


def test_the_client_imports_without_the_server() -> None:
    code = (
        "import sys, warehouse.client\n"
        "loaded = sorted(m for m in ('fastapi', 'sqlalchemy', 'api', 'starlette', 'uvicorn') if m in sys.modules)\n"
        "assert not loaded, loaded\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
