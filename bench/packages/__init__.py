"""Domain packages the benchmarks plan (not benchmarks themselves; bench.cli does not list this folder)."""
