"""Benchmarks: ``make bench`` runs every ``bench_*.py`` here and writes ``outputs/bench/*.json``."""
