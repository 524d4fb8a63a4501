"""WS /fleets/{id}/stream: every robot's planned route (`FleetSim.route`) as [row, col] cells."""

import pytest


@pytest.mark.parametrize("planner", ["baseline", "pibt"])
def test_the_stream_carries_each_robots_planned_route(client, make_fleet, planner):
    fleet = make_fleet(robots=2, humans=0, planner=planner)
    client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": 1})
    longest = 0
    with client.websocket_connect(f"/fleets/{fleet['id']}/stream") as ws:
        assert ws.receive_json()["type"] == "snapshot"
        for _ in range(30):
            msg = ws.receive_json()
            for robot in msg["robots"]:
                route = robot["route"]
                assert isinstance(route, list) and all(len(c) == 2 for c in route)
                if route:
                    # the first cell is where the plan put the robot this tick; each next one a step or a wait
                    assert route[0] == robot["cell"]
                    for (r0, c0), (r1, c1) in zip(route, route[1:], strict=False):
                        assert abs(r1 - r0) + abs(c1 - c0) <= 1
                if robot["status"] == "idle" and planner == "pibt":
                    assert route == [] or route == [robot["cell"]]
                longest = max(longest, len(route))
    assert longest > (1 if planner == "baseline" else 0)
