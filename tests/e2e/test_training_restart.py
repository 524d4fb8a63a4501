"""A training run interrupted by kill -9 is taken over by the restarted service and trained to the end."""

import os
import time

from warehouse.client import Client


def _children_of(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
                if int(fields[1]) == pid:
                    out.append(int(entry))
            except (OSError, IndexError, ValueError):
                continue
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_training_run_survives_kill_9(start_server, tmp_path):
    db_url = f"sqlite:///{tmp_path}/train.db"
    env = {"WAREHOUSE_LEASE_SECONDS": "1"}
    first = start_server(db_url, **env)
    with Client(first.url, timeout=30) as api:
        run = api.create_training_run("rl", [1500], seed=4)
        deadline = time.monotonic() + 60
        while (current := api.get_training_run(run.id)).episode is None or current.episode < 20:
            assert time.monotonic() < deadline and current.status in ("queued", "running"), current
            time.sleep(0.1)
    workers = _children_of(first.process.pid)
    first.kill()
    second = start_server(db_url, **env)
    with Client(second.url, timeout=30) as api:
        done = api.wait_training_run(run.id, timeout=120)
        assert done.status == "succeeded", done
        assert done.policy_id is not None
        policy = api.get_policy(done.policy_id)
        assert policy.training_run_id == run.id
        assert len(api.list_policies()) == 1, "the orphaned worker must not store a second policy"
    # The worker of the killed service stops by itself instead of training on.
    deadline = time.monotonic() + 30
    while any(_alive(pid) for pid in workers):
        assert time.monotonic() < deadline, "an orphaned training worker is still running"
        time.sleep(0.2)
