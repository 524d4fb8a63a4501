"""The served simulation without a database: PIBT and the safety layer, fallback, step-aside, failures in flight, dispatch."""

import numpy as np
import pytest

from warehouse.fleet import COMPLETED, FAILED, QUEUED, FleetSim, QueuedTask, TaskState
from warehouse.layout import default_layout, parse_layout
from warehouse.pibt import STAY
from warehouse.policy import load_policy_bytes


@pytest.fixture(scope="module")
def policy():
    from curricula.train import train_policy

    trained, _ = train_policy(default_layout(), episodes=(5, 5, 5, 5), seed=0)
    return load_policy_bytes(trained.to_bytes())


def _run(sim, tasks, max_ticks=20000, check=None):
    pending = list(tasks)
    done, requeued = {}, 0
    while len(done) < len(tasks) and sim.tick_count < max_ticks:
        before = {r.index: r.cell for r in sim.robots}
        changes = sim.tick(pending[: sim.idle_robots()])
        if check:
            check(sim, before)
        for c in changes:
            if c.status == "assigned":
                pending = [p for p in pending if p.id != c.task_id]
            elif c.status in (COMPLETED, FAILED):
                done[c.task_id] = c.status
            elif c.status == QUEUED:
                requeued += 1
                old = next(t for t in tasks if t.id == c.task_id)
                pending.insert(0, QueuedTask(old.id, old.desk, old.goal, c.attempts, old.max_attempts))
    return done, requeued


def _safety_check(sim, before):
    cells = [r.cell for r in sim.robots]
    assert len(set(cells)) == len(cells), "two robots on one cell"
    humans = set(sim.humans)
    lay = sim.layout
    for r in sim.robots:
        assert r.cell not in humans, "a robot on a human"
        assert lay.cell(r.cell) not in lay.shelves, "a robot on a shelf"
        moved = abs(lay.cell(r.cell)[0] - lay.cell(before[r.index])[0]) + abs(lay.cell(r.cell)[1] - lay.cell(before[r.index])[1])
        assert moved <= 1
    for r in sim.robots:
        for o in sim.robots:
            if o.index != r.index and r.cell != before[r.index]:
                assert not (r.cell == before[o.index] and o.cell == before[r.index]), "two robots swapped cells"


@pytest.mark.parametrize("planner", ["qtable", "pibt", "qtable-greedy"])
def test_many_deliveries_without_a_collision(policy, planner):
    rng = np.random.default_rng(3)
    sim = FleetSim.new(default_layout(), policy if planner != "pibt" else None, 3, 2, seed=3, planner=planner)
    tasks = [QueuedTask(i, int(rng.integers(3)), int(rng.integers(3)), 0, 3) for i in range(60)]
    done, requeued = _run(sim, tasks, check=_safety_check)
    assert len(done) == 60 and set(done.values()) == {COMPLETED}
    assert sim.collisions == 0 and requeued == 0
    assert sum(r.deliveries for r in sim.robots) == 60


def test_a_policy_that_knows_nothing_still_delivers_through_the_fallback(policy):
    blank = type(policy)(q_tables=np.zeros_like(policy.q_tables), metadata=policy.metadata, layout=policy.layout)
    sim = FleetSim.new(default_layout(), blank, 3, 2, seed=0, fallback_after=4, planner="qtable-greedy")
    done, _ = _run(sim, [QueuedTask(i, i % 3, (i + 1) % 3, 0, 3) for i in range(6)], check=_safety_check)
    assert set(done.values()) == {COMPLETED}
    assert sum(r.fallbacks for r in sim.robots) > 0 and sim.collisions == 0


def test_under_pibt_a_blank_policy_moves_by_distance_and_a_misleading_one_falls_back(policy):
    lay = default_layout()
    blank = type(policy)(q_tables=np.zeros_like(policy.q_tables), metadata=policy.metadata, layout=policy.layout)
    solo = FleetSim.new(lay, blank, 1, 0, seed=0)
    done, _ = _run(solo, [QueuedTask(1, 0, 1, 0, 3)], check=_safety_check)
    start = lay.index(lay.robot_starts[0])
    desk, goal = lay.index(lay.desks[0]), lay.index(lay.goals[1])
    route = lay.distances_to(desk)[start] + lay.distances_to(goal)[desk] + lay.distances_to(desk)[goal]
    assert done == {1: COMPLETED} and solo.robots[0].moves == route and solo.robots[0].fallbacks == 0
    # Every state prefers "up": robots run into the top wall, stall, and shortest-distance preferences take over.
    up = np.zeros_like(policy.q_tables)
    up[..., 0] = 1.0
    misleading = type(policy)(q_tables=up, metadata=policy.metadata, layout=policy.layout)
    # (q_away="q": in Q-order throughout; by default rule 8 puts the closer moves first, so they need no fallback.)
    sim = FleetSim.new(lay, misleading, 3, 2, seed=0, fallback_after=4, q_away="q")
    done, _ = _run(sim, [QueuedTask(i, i % 3, (i + 1) % 3, 0, 3) for i in range(6)], check=_safety_check)
    assert set(done.values()) == {COMPLETED}
    assert sum(r.fallbacks for r in sim.robots) > 0 and sim.collisions == 0
    sim = FleetSim.new(lay, misleading, 3, 2, seed=0, fallback_after=4)
    done, _ = _run(sim, [QueuedTask(i, i % 3, (i + 1) % 3, 0, 3) for i in range(6)], check=_safety_check)
    assert set(done.values()) == {COMPLETED} and sim.collisions == 0


def test_a_robot_waits_rather_than_enter_a_human_and_gives_up_after_max_attempts():
    from curricula.train import train_policy

    lay = parse_layout("D...\nR...\n....\n.G.H")
    pol, _ = train_policy(lay, episodes=(5, 5, 5, 5), seed=0)
    sim = FleetSim.new(lay, pol, 1, 1, seed=0, human_move_prob=0.0, stuck_after=30)
    sim.humans = [lay.index(lay.goals[0])]  # a human who never leaves the goal
    done, requeued = _run(sim, [QueuedTask(1, 0, 0, 0, 2)], check=_safety_check)
    assert done == {1: FAILED} and requeued == 1
    assert sim.robots[0].waits > 0 and sim.collisions == 0


def test_an_idle_robot_steps_aside_from_a_desk_another_robot_needs(policy):
    sim = FleetSim.new(default_layout(), policy, 3, 0, seed=0)
    lay = sim.layout
    sim.robots[1].cell = lay.index(lay.desks[1])  # robot 1 parked on desk 1, idle
    done, _ = _run(sim, [QueuedTask(1, 1, 0, 0, 3)], check=_safety_check)  # robot 1 is nearest and takes it
    assert done == {1: COMPLETED}
    sim2 = FleetSim.new(default_layout(), policy, 2, 0, seed=0)
    sim2.robots[0].cell = lay.index((5, 4))
    sim2.robots[0].task = TaskState(8, 1, 1, "picking", 1, 3)  # robot 0 picks at desk 1 and comes home to desk 0
    sim2.robots[1].cell = lay.index(lay.desks[0])  # robot 1 idle, parked on robot 0's home desk
    for _ in range(400):
        sim2.tick()
        if sim2.robots[0].task is None:
            break
    assert sim2.robots[0].task is None and sim2.robots[0].deliveries == 1
    assert sim2.robots[0].cell == lay.index(lay.desks[0]) and sim2.robots[1].step_asides >= 1


def test_dispatch_takes_the_nearest_idle_robot(policy):
    lay = default_layout()
    sim = FleetSim.new(lay, policy, 3, 0, seed=0)
    changes = sim.tick([QueuedTask(1, 2, 0, 0, 3), QueuedTask(2, 0, 0, 0, 3)])
    assigned = {c.task_id: c.robot for c in changes if c.status == "assigned"}
    assert assigned == {1: 2, 2: 0}  # robot i starts under desk i


@pytest.mark.parametrize("planner", ["qtable", "pibt", "qtable-greedy"])
def test_one_cell_aisles_with_humans_do_not_deadlock(planner):
    """Robots in a one-cell aisle step aside for each other and for a human boxed in between them."""
    from curricula.train import train_policy

    lay = parse_layout("D.D.D.\nR.R.R.\n.##.#.\n.#..#.\n.#G.#H\n.##.#.\nG....H")
    pol, _ = train_policy(lay, episodes=(5, 5, 5, 5), seed=0)
    rng = np.random.default_rng(0)
    sim = FleetSim.new(lay, pol, 3, 2, seed=0, stuck_after=400, planner=planner)
    tasks = [QueuedTask(i, int(rng.integers(3)), int(rng.integers(2)), 0, 3) for i in range(40)]
    done, _ = _run(sim, tasks, check=_safety_check)
    assert len(done) == 40 and set(done.values()) == {COMPLETED}
    assert sim.collisions == 0


def test_baseline_planner_fleet_needs_no_policy_and_never_collides():
    from warehouse.fleet import COMPLETED, FleetSim, QueuedTask
    from warehouse.layout import default_layout

    lay = default_layout()
    sim = FleetSim.new(lay, None, 3, 2, seed=4, planner="baseline")
    queue = [QueuedTask(id=k, desk=k % 3, goal=(k * 2) % 3, attempts=0, max_attempts=3) for k in range(10)]
    done: set[int] = set()
    for _ in range(3000):
        changes = sim.tick(queue)
        assigned = {c.task_id for c in changes if c.status == "assigned"}
        queue = [q for q in queue if q.id not in assigned]
        done |= {c.task_id for c in changes if c.status == COMPLETED}
        assert sim.collisions == 0
        if len(done) == 10:
            break
    assert len(done) == 10
    assert sum(r.deliveries for r in sim.robots) == 10


def test_qtable_planner_needs_a_policy():
    import pytest

    from warehouse.fleet import FleetSim
    from warehouse.layout import default_layout

    with pytest.raises(ValueError, match="policy"):
        FleetSim.new(default_layout(), None, 3, 2, seed=0)


@pytest.mark.parametrize("planner", ["qtable", "pibt"])
def test_pibt_fleets_of_many_robots_among_humans_never_collide(policy, planner):
    """Seven robots and four walking humans on the default warehouse, every tick checked."""
    from warehouse.layout import with_robot_starts

    lay = with_robot_starts(default_layout(), 7)
    pol = policy if planner == "qtable" else None
    if pol is not None:
        pol = type(policy)(q_tables=policy.q_tables, metadata=policy.metadata, layout=lay)
    rng = np.random.default_rng(11)
    sim = FleetSim.new(lay, pol, 7, min(4, len(lay.human_starts)), seed=11, planner=planner)
    tasks = [QueuedTask(i, int(rng.integers(3)), int(rng.integers(3)), 0, 3) for i in range(40)]
    done, _ = _run(sim, tasks, check=_safety_check)
    assert len(done) == 40 and set(done.values()) == {COMPLETED}
    assert sim.collisions == 0 and sum(r.deliveries for r in sim.robots) == 40


@pytest.mark.parametrize("q_mask", ["static", "training"])
def test_the_qtable_planner_follows_the_q_values_when_nothing_is_in_the_way(policy, q_mask):
    """A lone robot under PIBT takes the allowed move of highest Q-value, even where that is not the shortest step
    (with ``q_away="q"``; the default's rule 8 is checked in the next test)."""
    rng = np.random.default_rng(5)
    scrambled = type(policy)(q_tables=rng.normal(size=policy.q_tables.shape), metadata=policy.metadata, layout=policy.layout)
    sim = FleetSim.new(default_layout(), scrambled, 1, 0, seed=0, fallback_after=10**6, stuck_after=10**6, q_mask=q_mask,
                       near_tie_steps=0, q_away="q")
    sim.tick([QueuedTask(1, 2, 1, 0, 3)])
    assert sim.robots[0].task is not None
    sim.robots[0].task.status = "picking"  # what the next tick would do first
    checked = off_shortest = 0
    for _ in range(30):
        r = sim.robots[0]
        if r.task is None:
            break
        dest = sim.destination(r)
        assert dest is not None
        occ = sim._occupancy()
        robot_at = [-1] * sim.layout.n_cells
        robot_at[r.cell] = 0
        s, mask = sim._observe(r, dest, occ, robot_at)
        if q_mask == "static":
            mask = None
        row = sim._tables[0][s]
        # The policy has 5 actions: the fifth (STAY) is waiting, ranked by its Q-value like the moves.
        allowed = [a for a in range(len(row)) if (mask is None or mask[a])
                   and (a == STAY or (sim._nbrs[r.cell][a] >= 0 and not sim._shelf[sim._nbrs[r.cell][a]]))]
        best = max(allowed, key=lambda a: row[a])
        target = r.cell if best == STAY else sim._nbrs[r.cell][best]
        dist = sim._dist[dest]
        off_shortest += dist[target] >= dist[r.cell]
        before = r.cell
        sim.tick()
        assert sim.robots[0].cell == target, (before, target, sim.robots[0].cell)
        checked += 1
    assert checked >= 10 and off_shortest >= 1


def test_plain_pibt_needs_no_policy_and_the_greedy_planner_does():
    with pytest.raises(ValueError, match="qtable-greedy planner needs a policy"):
        FleetSim.new(default_layout(), None, 2, 0, seed=0, planner="qtable-greedy")
    with pytest.raises(ValueError, match="planner: expected one of"):
        FleetSim.new(default_layout(), None, 2, 0, seed=0, planner="astar")  # type: ignore[arg-type]
    sim = FleetSim.new(default_layout(), None, 2, 0, seed=0, planner="pibt")
    done, _ = _run(sim, [QueuedTask(1, 0, 2, 0, 3), QueuedTask(2, 1, 0, 0, 3)], check=_safety_check)
    assert done == {1: COMPLETED, 2: COMPLETED}
    # Plain PIBT with one robot and nobody in the way takes a shortest route: desk -> goal -> desk.
    lay = default_layout()
    solo = FleetSim.new(lay, None, 1, 0, seed=0, planner="pibt")
    _run(solo, [QueuedTask(1, 0, 1, 0, 3)])
    start = lay.index(lay.robot_starts[0])
    desk, goal = lay.index(lay.desks[0]), lay.index(lay.goals[1])
    route = lay.distances_to(desk)[start] + lay.distances_to(goal)[desk] + lay.distances_to(desk)[goal]
    assert solo.robots[0].moves == route


def _blank(lay):
    from curricula.train import train_policy

    trained, _ = train_policy(lay, episodes=(5, 5, 5, 5), seed=0)
    return type(trained)(q_tables=np.zeros_like(trained.q_tables), metadata=trained.metadata, layout=lay)


def test_an_unvisited_row_falls_back_to_the_distance_order_and_a_long_stall_ranks_staying_last():
    """A row training never changed gives plain PIBT's order (wait before stepping back); after 3 x fallback_after
    ticks without progress, staying ranks last, so a robot facing a human that does not move steps back."""
    lay = parse_layout("RD.HG")
    sim = FleetSim.new(lay, _blank(lay), 1, 1, seed=0, human_move_prob=0.0, fallback_after=6, stuck_after=10**6)
    sim.tick([QueuedTask(1, 0, 0, 0, 3)])
    r = sim.robots[0]
    for _ in range(10):
        sim.tick()
        if r.cell == lay.index((0, 2)):
            break
    assert r.cell == lay.index((0, 2)) and r.task is not None and r.task.status == "delivering"
    assert sim.unvisited_rows > 0 and r.fallbacks == 0
    cells = []
    for _ in range(3 * sim.fallback_after + 2):
        sim.tick()
        cells.append(r.cell)
    here = lay.index((0, 2))
    # the human blocks the only shortest step: the robot waits (the distance order puts staying before stepping
    # back), until its stall reaches 3 x fallback_after; then it steps back toward its desk
    assert cells[: 3 * sim.fallback_after - 2] == [here] * (3 * sim.fallback_after - 2)
    assert lay.index((0, 1)) in cells[3 * sim.fallback_after - 2:]
    assert sim.collisions == 0


@pytest.mark.parametrize("q_row", ["uncontested", "observed"])
def test_the_qtable_planner_reads_the_uncontested_row_by_default(policy, q_row):
    """With an occupancy encoding the served order comes from the robot's row with no neighbour contested
    (q_row="uncontested"), not from the row of the bits it observes (q_row="observed")."""
    lay = default_layout()
    tables = np.zeros_like(policy.q_tables)
    pol = type(policy)(q_tables=tables, metadata=policy.metadata, layout=lay)
    sim = FleetSim.new(lay, pol, 2, 0, seed=0, q_row=q_row, fallback_after=10**6, stuck_after=10**6)
    start = lay.index((5, 5))
    sim.robots[0].cell = start
    sim.robots[0].task = TaskState(1, 0, 0, "picking", 1, 3)  # heading to desk 0
    sim.robots[1].cell = sim._nbrs[start][3]  # a robot on its right: a contested neighbour
    r = sim.robots[0]
    dest = sim.destination(r)
    assert dest is not None
    occ = sim._occupancy()
    robot_at = [-1] * lay.n_cells
    for x in sim.robots:
        robot_at[x.cell] = x.index
    s, _ = sim._observe(r, dest, occ, robot_at)
    clear = sim.encoding.encode(start, dest, 0)
    assert s != clear  # the observed row is not the uncontested one
    dist = sim._dist[dest]
    toward = next(a for a in range(4) if (j := sim._nbrs[start][a]) >= 0 and dist[j] == dist[start] - 1)
    away = next(a for a in range(4) if (j := sim._nbrs[start][a]) >= 0 and not sim._shelf[j] and a != toward
                and j != sim.robots[1].cell)
    tables[0, s, away] = 1.0
    tables[0, clear, toward] = 1.0
    sim._tables = [pol.table_for(i) for i in range(2)]
    sim.tick()
    expected = toward if q_row == "uncontested" else away
    assert r.cell == sim._nbrs[start][expected]


@pytest.mark.parametrize("steps", [0, 2])
def test_a_near_tie_within_gamma_squared_goes_to_the_nearer_move(policy, steps):
    """near_tie_steps=2 (the default): a move within gamma ** 2 of the row's best counts as equal, so the robot
    takes the nearer one; with 0 it follows the higher Q-value."""
    lay = default_layout()
    tables = np.zeros_like(policy.q_tables)
    pol = type(policy)(q_tables=tables, metadata=policy.metadata, layout=lay)
    sim = FleetSim.new(lay, pol, 1, 0, seed=0, near_tie_steps=steps, fallback_after=10**6, stuck_after=10**6,
                       q_away="q")  # the near-tie rule alone (rule 8 would put the closer move first anyway)
    r = sim.robots[0]
    r.task = TaskState(1, 0, 0, "picking", 1, 3)
    dest = sim.destination(r)
    assert dest is not None
    dist = sim._dist[dest]

    def step(cell, change):
        return [a for a in range(4) if (j := sim._nbrs[cell][a]) >= 0 and not sim._shelf[j] and dist[j] == dist[cell] + change]

    # a cell with exactly one move closer to desk 0 and one farther
    start = next(c for c in range(lay.n_cells) if not sim._shelf[c] and dist[c] > 2 and len(step(c, -1)) == 1 and step(c, 1))
    r.cell = start
    toward, away = step(start, -1)[0], step(start, 1)[0]
    gamma = pol.hyperparameters.gamma
    row = sim.encoding.encode(start, dest, 0)
    tables[0, row, away] = 1.0
    tables[0, row, toward] = gamma ** 2 + 1e-6
    sim._tables = [pol.table_for(0)]
    sim.tick()
    assert r.cell == sim._nbrs[start][toward if steps == 2 else away]


@pytest.mark.parametrize("planner", ["qtable", "pibt"])
@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_one_cell_aisles_with_humans_on_more_seeds_need_no_re_queue(planner, seed):
    """The long-stall rule (waiting ranks last after 3 x fallback_after ticks) lets a boxed-in human out: without it
    seeds 1, 3 and 5 failed tasks for qtable and seeds 3, 4 and 5 re-queued (or failed) tasks for plain PIBT."""
    from curricula.train import train_policy

    lay = parse_layout("D.D.D.\nR.R.R.\n.##.#.\n.#..#.\n.#G.#H\n.##.#.\nG....H")
    pol, _ = train_policy(lay, episodes=(5, 5, 5, 5), seed=0)
    rng = np.random.default_rng(seed)
    sim = FleetSim.new(lay, pol, 3, 2, seed=seed, stuck_after=400, planner=planner)
    tasks = [QueuedTask(i, int(rng.integers(3)), int(rng.integers(2)), 0, 3) for i in range(40)]
    done, requeued = _run(sim, tasks, check=_safety_check)
    assert len(done) == 40 and set(done.values()) == {COMPLETED} and requeued == 0
    assert sim.collisions == 0


@pytest.mark.parametrize("jam_cost", [None, 0, 10])
def test_the_jam_rule_routes_round_a_human_standing_in_a_one_cell_aisle(jam_cost):
    """The jam rule (`FleetSim.jam_cost`): a human standing in the short route's 1-wide aisle makes plain PIBT wait
    behind it, while with the rule the robot takes the longer route round and delivers. Default: off for plain PIBT."""
    lay = parse_layout("RD.H.G\n.####.\n......")
    sim = FleetSim.new(lay, None, 1, 1, seed=0, planner="pibt", human_move_prob=0.0, jam_cost=jam_cost)
    assert sim._jam_cost == (0 if jam_cost is None else jam_cost)
    done, _ = _run(sim, [QueuedTask(1, 0, 0, 0, 3)], max_ticks=60, check=_safety_check)
    assert sim.humans == [lay.index((0, 3))]
    if sim._jam_cost > 0:
        assert done == {1: COMPLETED} and sim.robots[0].deliveries == 1
    else:
        assert done == {} and sim.robots[0].deliveries == 0


def test_the_qtable_planner_has_the_jam_rule_by_default_and_bad_values_are_named(policy):
    from warehouse.fleet import JAM_COST

    lay = default_layout()
    assert FleetSim.new(lay, policy, 2, 0, seed=0)._jam_cost == JAM_COST
    assert FleetSim.new(lay, policy, 2, 0, seed=0, jam_cost=0)._jam_cost == 0
    for bad in (-1, 2.5):
        with pytest.raises(ValueError, match="jam_cost"):
            FleetSim.new(lay, policy, 2, 0, seed=0, jam_cost=bad)
    with pytest.raises(ValueError, match="jam_after"):
        FleetSim.new(lay, None, 2, 0, seed=0, planner="pibt", jam_after=0)


@pytest.mark.parametrize("planner", ["qtable", "pibt"])
def test_jam_rule_fleets_among_walking_humans_never_collide(policy, planner):
    """Seven robots, four walking humans, the jam rule on (both PIBT planners): every tick checked."""
    from warehouse.layout import with_robot_starts

    lay = with_robot_starts(default_layout(), 7)
    pol = None if planner == "pibt" else type(policy)(q_tables=policy.q_tables, metadata=policy.metadata, layout=lay)
    rng = np.random.default_rng(3)
    sim = FleetSim.new(lay, pol, 7, min(4, len(lay.human_starts)), seed=3, planner=planner, jam_cost=10, jam_after=2)
    tasks = [QueuedTask(i, int(rng.integers(3)), int(rng.integers(3)), 0, 3) for i in range(30)]
    done, _ = _run(sim, tasks, check=_safety_check)
    assert len(done) == 30 and set(done.values()) == {COMPLETED} and sim.collisions == 0


def test_by_default_a_q_ordered_robot_never_steps_away_by_choice(policy):
    """Rule 8 (`FleetSim.q_away="after-wait"`): with scrambled Q-values a lone robot still comes closer every tick,
    taking the closer move of highest Q-value; with ``"q"`` the same values send it away at least once."""
    rng = np.random.default_rng(5)
    scrambled = type(policy)(q_tables=rng.normal(size=policy.q_tables.shape), metadata=policy.metadata, layout=policy.layout)
    away = {}
    for rule in ("after-wait", "q"):
        sim = FleetSim.new(default_layout(), scrambled, 1, 0, seed=0, fallback_after=10**6, stuck_after=10**6,
                           near_tie_steps=0, q_away=rule)
        sim.tick([QueuedTask(1, 2, 1, 0, 3)])
        away[rule] = ticks = 0
        while sim.robots[0].task is not None and ticks < 200:
            r = sim.robots[0]
            dest = sim.destination(r)
            before, dist = r.cell, sim._dist[dest] if dest is not None else None
            if rule == "after-wait" and dest is not None:
                row = sim._tables[0][sim.encoding.encode(r.cell, dest, 0)]
                closer = [a for a in range(4) if (j := sim._nbrs[r.cell][a]) >= 0 and not sim._shelf[j]
                          and dist[j] < dist[r.cell]]
                expected = sim._nbrs[r.cell][max(closer, key=lambda a: row[a])]
            sim.tick()
            ticks += 1
            if dest is not None and sim.destination(sim.robots[0]) == dest:  # same leg: compare distances
                away[rule] += dist[sim.robots[0].cell] >= dist[before]
                if rule == "after-wait":
                    assert sim.robots[0].cell == expected
        if rule == "after-wait":
            assert sim.robots[0].task is None and sim.robots[0].deliveries == 1
    assert away["after-wait"] == 0 and away["q"] >= 1
    with pytest.raises(ValueError, match="q_away"):
        FleetSim.new(default_layout(), policy, 1, 0, seed=0, q_away="never")  # type: ignore[arg-type]


def test_a_robot_leaving_a_dead_end_outranks_the_robots_behind_it():
    """pockets_21's goals end one-cell pockets: without the escape rule the robot that has just delivered there
    ranked lowest and the robots behind it, heading for the same goal, kept it in (4 deliveries in 1,000 ticks
    on this seed)."""
    from warehouse.layout import resolve_layout
    from warehouse.lifelong import TaskQueue, TaskStream, TaskWorld, run_world

    lay = resolve_layout("pockets_21")
    sim = FleetSim.new(lay, None, 3, 2, seed=1, planner="pibt")
    seen, before = [], [r.cell for r in sim.robots]

    def check(_t):
        for r, was in zip(sim.robots, before, strict=True):
            # the bonus lasts while the robot is in the dead end (it is taken back on the tick after it steps out)
            assert r.escape == 0 or lay.dead_end_mask[r.cell] or lay.dead_end_mask[was]
            if r.escape:
                seen.append(r.leg_ticks > max((x.leg_ticks for x in sim.robots if not x.escape), default=-1))
        before[:] = [r.cell for r in sim.robots]

    run_world(TaskWorld(sim, TaskQueue(stream=TaskStream(lay, 1))), sim.planner_object, 1000, on_tick=check)
    assert seen and all(seen)
    assert sum(r.deliveries for r in sim.robots) >= 30
