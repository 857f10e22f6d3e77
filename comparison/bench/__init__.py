"""``avalanches bench``: throughput of every engine and analysis, on one core.

Speeds are measured here and nowhere else (tests never time anything).  Each
module listed in :data:`BENCHMARK_MODULES` has ``benchmarks(quick) -> list[dict]``
whose entries carry ``name``, ``value`` and ``unit`` plus details.  Numbers from
one invocation are comparable with each other; across invocations on a shared
machine, compare ratios measured within one run.
"""

from __future__ import annotations

import importlib
import os
import platform

BENCHMARK_MODULES = (
    "comparison.bench.discs",
    "comparison.bench.lattice",
    "comparison.bench.reference",
    "comparison.bench.lammps",
    "comparison.bench.analysis",
)


def run_benchmarks(quick: bool = False) -> dict:
    results = []
    for module_name in BENCHMARK_MODULES:
        results.extend(importlib.import_module(module_name).benchmarks(quick=quick))
    return {"machine": {"cores": os.cpu_count(), "processor": platform.processor(),
                        "python": platform.python_version()},
            "quick": quick, "results": results}


def format_table(report: dict) -> str:
    lines = [f"cores: {report['machine']['cores']}  python {report['machine']['python']}"]
    width = max((len(r["name"]) for r in report["results"]), default=10)
    for result in report["results"]:
        lines.append(f"{result['name']:<{width}}  {result['value']:>14.4g} {result['unit']}")
    return "\n".join(lines)
