"""Benchmarks: ``etamp bench NAME`` runs ``main(argv)`` of ``bench/<name>.py`` (bench/cli.py)."""
