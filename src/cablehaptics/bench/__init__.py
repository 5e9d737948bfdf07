"""Benchmarks: one module per topic, each exposing ``run(quick: bool) -> dict``.

``cablehaptics bench`` (see :mod:`cablehaptics.bench.runner`) runs them all and checks the targets.
"""
