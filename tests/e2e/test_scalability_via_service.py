"""The scalability experiment exercises the real API: the same repetition in process and through the service."""

from __future__ import annotations

from curricula.scalability import ScalabilityRun, run_scalability


def test_scalability_repetition_through_the_service(start_server, tmp_path):
    server = start_server()
    for method in ("baseline", "pibt", "tl-cl"):
        run = ScalabilityRun(robots=3, method=method, rep=0, episodes=(20, 20, 20, 40), policy_dir=str(tmp_path),
                             via_service=server.url)
        res = run_scalability(run)
        assert res.finished and res.deliveries_completed == 10
        assert res.collisions == 0
        assert res.ticks > 0
