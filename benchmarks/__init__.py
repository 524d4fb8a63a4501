"""Speed and scale measurements of the simulator, the trainer and the service, on one harness (`benchmarks.harness`).

Run each from the repository root as ``python -m benchmarks.NAME``; see benchmarks/README.md."""
