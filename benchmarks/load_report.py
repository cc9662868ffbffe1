"""The verdicts and the table of ``benchmarks/load.py``: each target met or not, computed
from the measured figures."""

from __future__ import annotations

__all__ = ["TARGETS", "verdicts", "print_table"]

TARGETS = {
    "closed_submits_per_s": 1000.0,
    "closed_ratio_to_baseline": 0.9,
    "paced_submit_p99_ms": 20.0,
    "neighbour_wait_p99_s": 3.0,
    "rss_server_and_workers_mb": 800.0,
    "data_dir_mb": 200.0,
}


def verdicts(r: dict) -> dict[str, bool]:
    """Each target met or not, from the measured figures."""
    found: dict[str, bool] = {}
    for name in ("closed", "paced"):
        if name in r:
            found[f"{name}_none_lost_or_duplicated"] = (
                r[name]["lost"] == 0
                and r[name]["duplicated"] == 0
                and r[name]["statuses"].get("succeeded") == r[name]["runs"]
            )
            found[f"{name}_rss"] = (
                r[name]["rss_server_and_workers_mb"] <= TARGETS["rss_server_and_workers_mb"]
            )
    if "closed" in r:
        found["closed_submits_per_s"] = (
            r["closed"]["submit_throughput_per_s"] >= TARGETS["closed_submits_per_s"]
        )
    if "closed_side_by_side" in r:
        found["closed_ratio_to_baseline"] = (
            r["closed_side_by_side"]["ratio_median"] >= TARGETS["closed_ratio_to_baseline"]
        )
    if "paced" in r:
        found["paced_submit_p99_ms"] = r["paced"]["submit_p99_ms"] <= TARGETS["paced_submit_p99_ms"]
    if "neighbour" in r:
        n = r["neighbour"]
        found["neighbour_wait_p99_s"] = (
            n["b_wait_p99_s"] <= TARGETS["neighbour_wait_p99_s"] and n["b_succeeded"] == n["b_runs"]
        )
    return found


def print_table(r: dict) -> None:
    print(
        f"load average (1 min) before / after: {r['load_average_1min_before']:.2f} / "
        f"{r['load_average_1min_after']:.2f} on {r['cpu_count']} cores"
    )
    print("| figure | measured | target | met |\n|---|---|---|---|")
    met = r["meets_targets"]
    if "closed" in r:
        c = r["closed"]
        print(
            f"| closed loop, {c['clients']} clients: submits/s | "
            f"{c['submit_throughput_per_s']:.0f} | >= 1000 | {met['closed_submits_per_s']} |"
        )
        print(
            f"| closed loop: submit p50 / p99 (bound clients/throughput) | "
            f"{c['submit_p50_ms']:.1f} / {c['submit_p99_ms']:.1f} ms "
            f"({c['latency_bound_ms']:.1f} ms) | | |"
        )
    if "closed_side_by_side" in r:
        x = r["closed_side_by_side"]
        shown = ", ".join(f"{p['baseline_per_s']:.0f} -> {p['this_per_s']:.0f}" for p in x["pairs"])
        print(
            f"| closed loop side by side with {x['baseline']}: submits/s per pair, median "
            f"ratio | {shown}; {x['ratio_median']:.2f} | >= 0.9 | "
            f"{met['closed_ratio_to_baseline']} |"
        )
    if "paced" in r:
        p = r["paced"]
        print(
            f"| {p['mode']}: submit p50 / p99 | {p['submit_p50_ms']:.1f} / "
            f"{p['submit_p99_ms']:.1f} ms | p99 <= 20 ms | {met['paced_submit_p99_ms']} |"
        )
    for name in ("closed", "paced"):
        if name in r:
            x = r[name]
            print(
                f"| {name}: lost / duplicated / succeeded | {x['lost']} / {x['duplicated']}"
                f" / {x['statuses'].get('succeeded', 0)} | 0 / 0 / {x['runs']} | "
                f"{met[f'{name}_none_lost_or_duplicated']} |"
            )
            print(
                f"| {name}: peak RSS server + workers | {x['rss_server_and_workers_mb']:.0f} MB"
                f" | <= 800 MB | {met[f'{name}_rss']} |"
            )
    if "neighbour" in r:
        n = r["neighbour"]
        print(
            f"| noisy neighbour ({n['a_sweeps']}x{n['a_points_each']} A points, "
            f"{n['workers']} workers): B queue wait p50 / p99 / max | "
            f"{n['b_wait_p50_s']:.2f} / {n['b_wait_p99_s']:.2f} / {n['b_wait_max_s']:.2f} s"
            f" | p99 <= 3 s | {met['neighbour_wait_p99_s']} |"
        )
        print(
            f"| noisy neighbour: one A run's wall time (median; B waits for at most the "
            f"rest of one) | {n['a_run_wall_median_s'] or float('nan'):.2f} s | | |"
        )
