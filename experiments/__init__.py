"""Method studies (training variants, served planner rules, hard layouts), run as ``python -m experiments.NAME``
from the repository root; they share `benchmarks.harness`. See benchmarks/README.md."""
