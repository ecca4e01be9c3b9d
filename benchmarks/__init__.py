"""Benchmarks: throughput of the batched engine against raw MuJoCo and the naive path."""
