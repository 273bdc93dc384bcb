"""The chaos report: every fault with its detection and recovery times, the invariants,
and a readable summary (also the fault-figures table of the README)."""

from __future__ import annotations

import statistics
from typing import Any

from chaos.faults import Record
from chaos.invariants import Invariants
from chaos.observe import Observer
from chaos.schedule import KINDS
from chaos.swarm import ROUTER, WORLD, Swarm, robot_name


def _stats(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    return {
        "min": round(min(values), 4),
        "median": round(statistics.median(values), 4),
        "max": round(max(values), 4),
    }


def by_kind(records: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Counts and detection/recovery spreads per fault kind."""
    out: dict[str, dict[str, Any]] = {}
    for kind in KINDS:
        rows = [r for r in records if r["kind"] == kind]
        if not rows:
            continue
        detected = [r["detected_after_s"] for r in rows if r["detected_after_s"] is not None]
        recovered = [r["recovered_after_s"] for r in rows if r["recovered_after_s"] is not None]
        out[kind] = {
            "injected": len(rows),
            "detected": len(detected),
            "recovered": len(recovered),
            "ok": sum(bool(r["ok"]) for r in rows),
            "detection_s": _stats(detected),
            "recovery_s": _stats(recovered),
        }
    return out


def build(
    config: dict[str, Any],
    records: list[Record],
    invariants: Invariants,
    observer: Observer | None,
    swarm: Swarm,
    wall_s: float,
    errors: list[str],
) -> dict[str, Any]:
    faults = [r.to_json() for r in records]
    m = observer.metrics if observer else {}
    clustered_at = observer.clustered_at if observer else None
    checks = {c.name: c.to_json() for c in invariants.checks()}
    checks["clustering_completed"] = {"ok": clustered_at is not None, "at_sim_s": clustered_at}
    held = all(c.ok for c in invariants.checks()) and invariants.cubes.checked > 0
    ok = held and not errors and all(r.ok for r in records)
    logs = {}
    if not ok:  # the last lines of every process, to see why
        names = [ROUTER, WORLD, *(robot_name(r) for r in swarm.started)]
        logs = {n: list(swarm.launcher.tails.get(n, ())) for n in names}
    return {
        "ok": ok,
        "invariants_held": held,
        "clustered": clustered_at is not None,
        "time_to_single_cluster_s": clustered_at,
        "sim_time_s": m.get("t", 0.0),
        "wall_time_s": round(wall_s, 2),
        "cubes_start": invariants.cube_count,
        "cubes_end": m.get("cubes"),
        "largest_cluster": m.get("largest"),
        "clusters": m.get("clusters"),
        "robots_started": len(swarm.started),
        "robots_killed": len(swarm.dead),
        "robots_alive_end": m.get("robots_alive"),
        "travel_m": {str(k): round(v, 3) for k, v in sorted(invariants.travel_m.items())},
        "faults": faults,
        "by_kind": by_kind(faults),
        "invariants": checks,
        "errors": errors,
        "config": config,
        "logs": logs,
    }


def _ms(value: float | None) -> str:
    return "-" if value is None else f"{value * 1000:.0f} ms" if value < 1 else f"{value:.2f} s"


def _spread(stats: dict[str, float] | None) -> str:
    if stats is None:
        return "-"
    if stats["min"] == stats["max"]:
        return _ms(stats["median"])
    return f"{_ms(stats['median'])} ({_ms(stats['min'])} to {_ms(stats['max'])})"


def figures_table(reports: list[dict[str, Any]]) -> str:
    """Markdown: per fault kind, over all the reports, injected/detected/recovered counts
    and the median (min to max) detection and recovery times."""
    rows = [f for r in reports for f in r["faults"]]
    lines = [
        "| fault | injected | detected | recovered | detection median (min to max) "
        "| recovery median (min to max) |",
        "|---|---|---|---|---|---|",
    ]
    for kind, s in by_kind(rows).items():
        lines.append(
            f"| {kind} | {s['injected']} | {s['detected']} | {s['recovered']} "
            f"| {_spread(s['detection_s'])} | {_spread(s['recovery_s'])} |"
        )
    return "\n".join(lines)


def invariants_table(reports: list[dict[str, Any]]) -> str:
    names = list(reports[0]["invariants"]) if reports else []
    lines = ["| invariant | held in | checks | violations |", "|---|---|---|---|"]
    for name in names:
        rows = [r["invariants"][name] for r in reports]
        held = sum(bool(r["ok"]) for r in rows)
        checks = sum(r.get("checked", 0) for r in rows)
        bad = sum(r.get("violations", 0) for r in rows)
        count = "-" if name == "clustering_completed" else str(checks)
        lines.append(f"| {name} | {held} of {len(rows)} runs | {count} | {bad} |")
    return "\n".join(lines)


def summary(rep: dict[str, Any]) -> str:
    """The report for a person: one line per fault, then the invariants."""
    out = [
        f"chaos run: {'OK' if rep['ok'] else 'FAILED'}  sim {rep['sim_time_s']:.1f} s  "
        f"wall {rep['wall_time_s']:.1f} s  robots started {rep['robots_started']}, "
        f"killed {rep['robots_killed']}, alive at the end {rep['robots_alive_end']}",
        "",
        f"{'fault':<11} {'target':>6} {'at sim':>8} {'detected':>10} {'recovered':>10}  note",
    ]
    for f in rep["faults"]:
        note = f["error"] or ", ".join(f"{k}={v}" for k, v in f["detail"].items())
        target = "-" if f["target"] is None else str(f["target"])
        at = "-" if f["injected_sim"] is None else f"{f['injected_sim']:.1f}"
        out.append(
            f"{f['kind']:<11} {target:>6} {at:>8} {_ms(f['detected_after_s']):>10} "
            f"{_ms(f['recovered_after_s']):>10}  {note}"
        )
    out.append("")
    for name, c in rep["invariants"].items():
        if name == "clustering_completed":
            at = c["at_sim_s"]
            out.append(
                f"{name:<26} {'yes' if c['ok'] else 'no'}{f' at t={at:.1f} s' if at else ''}"
            )
        else:
            state = "held" if c["ok"] else f"VIOLATED {c['violations']}x: {c['examples'][:2]}"
            out.append(f"{name:<26} {state} ({c['checked']} checks)")
    for err in rep["errors"]:
        out.append(f"error: {err}")
    return "\n".join(out)
