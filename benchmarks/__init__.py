"""Benchmarks of rig (not tests): `python -m benchmarks` runs every section and writes
benchmarks/results.json and benchmarks/results.md. Each section is a module with a `run()` returning
a JSON-ready dict; a section that fails is recorded with its error and the others still run."""
