"""Prometheus metrics: one registry per app, an ASGI middleware for requests, collectors for fleets and tasks.

Requests are counted and timed by route template (`/tasks/{task_id}`, never
the raw path, so a scan of ids cannot grow the series without bound). Fleet
gauges come from the runtimes of this process (in memory); task gauges are
read from the database when /metrics is scraped, which is a plain `def`
route, so that query runs in the threadpool, never on the event loop.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from typing import TYPE_CHECKING, Any

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram
from prometheus_client.core import GaugeMetricFamily, Metric
from sqlalchemy import func, select
from starlette.types import ASGIApp, Message, Receive, Scope, Send

if TYPE_CHECKING:
    from api.db import Database
    from api.services.fleet_runtime import FleetManager

LATENCY_BUCKETS = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0)
DISPATCH_BUCKETS = (0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 120.0, 300.0, 900.0)
TICK_BUCKETS = (0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0)
ROUTE_LENGTH_BUCKETS = (5.0, 10.0, 20.0, 40.0, 80.0, 160.0, 320.0, 640.0, 1280.0)
ROUTE_TURN_BUCKETS = (0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0)
HUMAN_DISTANCE_BUCKETS = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 32.0)
UNMATCHED = "unmatched"
METHODS = frozenset({"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"})


class Metrics:
    """Everything /metrics shows for one app."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        r = self.registry
        self.requests = Counter(
            "warehouse_http_requests", "HTTP requests answered, by route template, method and status code.",
            ["route", "method", "status"], registry=r,
        )
        self.request_seconds = Histogram(
            "warehouse_http_request_duration_seconds", "Time to answer an HTTP request, by route template, method and status code.",
            ["route", "method", "status"], buckets=LATENCY_BUCKETS, registry=r,
        )
        self.streams = Gauge("warehouse_stream_connections", "Open WebSocket connections (fleet streams).", registry=r)
        self.dispatch_seconds = Histogram(
            "warehouse_dispatch_latency_seconds", "From a task's creation to its assignment to a robot (fleets of this process).",
            buckets=DISPATCH_BUCKETS, registry=r,
        )
        self.deliveries = Counter(
            "warehouse_deliveries", "Objects delivered at their goal, by fleet (fleets of this process).", ["fleet_id"], registry=r,
        )
        self.task_transitions = Counter(
            "warehouse_task_transitions", "Task status changes made by the fleets of this process, by new status.",
            ["status"], registry=r,
        )
        self.tick_seconds = Histogram(
            "warehouse_fleet_tick_duration_seconds", "Time to compute and store one fleet tick (fleets of this process).",
            buckets=TICK_BUCKETS, registry=r,
        )
        self.route_length = Histogram(
            "warehouse_task_route_length_cells", "Cells a robot moved for one completed task, from its assignment on.",
            buckets=ROUTE_LENGTH_BUCKETS, registry=r,
        )
        self.route_turns = Histogram(
            "warehouse_task_route_turns", "Quarter turns (90 degrees = 1) of the route of one completed task.",
            buckets=ROUTE_TURN_BUCKETS, registry=r,
        )
        self.route_human_min = Histogram(
            "warehouse_task_route_human_distance_min_cells",
            "Smallest distance from the robot to a human along the route of one completed task (tasks with humans "
            "on the floor).", buckets=HUMAN_DISTANCE_BUCKETS, registry=r,
        )
        self._watched: list[Any] = []

    def observe_route(self, length: float, turns: float, human_min: float | None) -> None:
        """One completed task's route (`warehouse.path_metrics.RouteFigures`)."""
        self.route_length.observe(length)
        self.route_turns.observe(turns)
        if human_min is not None:
            self.route_human_min.observe(human_min)

    def watch(self, db: Database, fleets: FleetManager) -> None:
        """From app start-up on, also report the fleets of this process and the tasks in the database."""
        for collector in (FleetCollector(fleets), TaskCollector(db.session)):
            self.registry.register(collector)
            self._watched.append(collector)

    def unwatch(self) -> None:
        for collector in self._watched:
            self.registry.unregister(collector)
        self._watched.clear()


ROUTE_GAUGES = (
    ("path_length_mean", "warehouse_fleet_path_length_per_delivery", "Cells moved by the fleet's robots per delivery."),
    ("turns_per_delivery", "warehouse_fleet_turns_per_delivery", "Quarter turns (90 degrees = 1) per delivery."),
    ("human_distance_mean", "warehouse_fleet_human_distance_mean",
     "Mean over the robot-ticks of the Euclidean distance (cells) from a robot to its nearest human."),
    ("human_distance_min", "warehouse_fleet_human_distance_min", "Smallest robot-to-human distance (cells) seen."),
    ("ticks_near_humans", "warehouse_fleet_ticks_near_humans", "Robot-ticks with a human closer than MinDist."),
    ("obstacle_distance_mean", "warehouse_fleet_obstacle_distance_mean",
     "Mean over the robot-ticks of the mean distance (cells) to the 10 closest shelf cells."),
    ("robots_near_humans", "warehouse_fleet_robots_near_humans", "Robots closer than MinDist to a human now."),
)
"""Route-metric gauges of a fleet: (key of `FleetRuntime.route_figures`, metric name, help). Figures are from the
fleet's start in this process; one not defined yet (no delivery, no human) is left out."""


class FleetCollector:
    """Tick, measured and target tick rate, and lag of each fleet this process ticks, and its route metrics
    (in memory, no I/O)."""

    def __init__(self, fleets: FleetManager) -> None:
        self.fleets = fleets

    @staticmethod
    def _families() -> tuple[GaugeMetricFamily, ...]:
        return (
            *(GaugeMetricFamily(name, text, labels=["fleet_id"]) for _, name, text in ROUTE_GAUGES),
            GaugeMetricFamily("warehouse_fleet_tick", "The fleet's current tick.", labels=["fleet_id"]),
            GaugeMetricFamily("warehouse_fleet_tick_rate_hz", "Ticks per second over the last few seconds.", labels=["fleet_id"]),
            GaugeMetricFamily(
                "warehouse_fleet_target_tick_rate_hz", "The tick rate the fleet runs at (0 = as fast as possible).", labels=["fleet_id"],
            ),
            GaugeMetricFamily(
                "warehouse_fleet_lag_seconds", "How late the fleet is on its tick schedule (0 when on time).", labels=["fleet_id"],
            ),
        )

    def describe(self) -> Iterable[Metric]:
        return self._families()

    def collect(self) -> Iterator[Metric]:
        families = self._families()
        route, (tick, rate, target, lag) = families[:len(ROUTE_GAUGES)], families[len(ROUTE_GAUGES):]
        now = time.monotonic()
        for runtime in self.fleets.runtimes():
            stats = runtime.tick_stats(now)
            label = [str(runtime.fleet_id)]
            tick.add_metric(label, stats.tick)
            rate.add_metric(label, stats.rate_hz)
            target.add_metric(label, stats.target_hz)
            lag.add_metric(label, stats.lag_seconds)
            figures = runtime.route_figures() or {}
            for family, (key, _, _) in zip(route, ROUTE_GAUGES, strict=True):
                value = figures.get(key)
                if value is not None:
                    family.add_metric(label, float(value))
        yield from families


class TaskCollector:
    """Tasks by fleet and status, and each fleet's queue length, read from the database at scrape time."""

    def __init__(self, session: Callable[..., Any]) -> None:
        self.session = session

    @staticmethod
    def _families() -> tuple[GaugeMetricFamily, GaugeMetricFamily]:
        return (
            GaugeMetricFamily("warehouse_tasks", "Tasks in the database, by fleet and status.", labels=["fleet_id", "status"]),
            GaugeMetricFamily("warehouse_queue_length", "Queued tasks waiting for a robot, by fleet.", labels=["fleet_id"]),
        )

    def describe(self) -> Iterable[Metric]:
        return self._families()

    def collect(self) -> Iterator[Metric]:
        from api.models import FleetRow, TaskRow
        from warehouse.fleet import QUEUED, TASK_STATUSES

        tasks, queue = self._families()
        with self.session(read_only=True) as s:
            fleet_ids = list(s.scalars(select(FleetRow.id).order_by(FleetRow.id)))
            counts = {(f, st): n for f, st, n in s.execute(
                select(TaskRow.fleet_id, TaskRow.status, func.count()).group_by(TaskRow.fleet_id, TaskRow.status)
            )}
        for fleet_id in fleet_ids:
            for status in TASK_STATUSES:
                tasks.add_metric([str(fleet_id), status], counts.get((fleet_id, status), 0))
            queue.add_metric([str(fleet_id)], counts.get((fleet_id, QUEUED), 0))
        yield from (tasks, queue)


def route_template(scope: Scope) -> str:
    """The path template of the route that answered (`/fleets/{fleet_id}`), or "unmatched"."""
    route = scope.get("route")
    path = getattr(route, "path", None)
    return path if isinstance(path, str) and path else UNMATCHED


class MetricsMiddleware:
    """Counts and times every HTTP request; counts open WebSockets."""

    def __init__(self, app: ASGIApp, metrics: Metrics) -> None:
        self.app = app
        self.metrics = metrics
        # The labelled children, looked up once per (route, method, status): `labels()` checks and locks each time.
        self._children: dict[tuple[str, str, str], tuple[Any, Any]] = {}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "websocket":
            self.metrics.streams.inc()
            try:
                await self.app(scope, receive, send)
            finally:
                self.metrics.streams.dec()
            return
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        status = 500
        started = time.perf_counter()

        async def send_status(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, send_status)
        finally:
            method = scope["method"] if scope["method"] in METHODS else "other"
            labels = (route_template(scope), method, str(status))
            children = self._children.get(labels)
            if children is None:
                children = self._children.setdefault(
                    labels, (self.metrics.requests.labels(*labels), self.metrics.request_seconds.labels(*labels)))
            children[0].inc()
            children[1].observe(time.perf_counter() - started)
