#!/usr/bin/env python3
"""Closed-loop control-step time of two pathint binaries on the same scenario, in one run.

Usage: benches/arm_reach_speedup.py BASELINE_BIN NEW_BIN [--scenario FILE] [--baseline-scenario FILE]
       [--episodes 10] [--rounds 3]

Each round runs `run SCENARIO --episodes N --json` with the baseline binary, then with the
new one (alternating, so that both see the same machine load), and reads every episode's
`median_step_ms`. It prints the median over the episodes of all rounds for each binary and their
ratio. The baseline may need its own copy of the scenario (an older scenario format): pass it with
--baseline-scenario.
"""
import argparse
import json
import statistics
import subprocess
import sys


def steps(binary, scenario, episodes):
    out = subprocess.run(
        [binary, "run", scenario, "--episodes", str(episodes), "--json"],
        check=True, capture_output=True, text=True).stdout
    report = json.loads(out)
    return [e["median_step_ms"] for e in report["episodes"]], [e.get("reach_error") for e in report["episodes"]]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("baseline")
    p.add_argument("new")
    p.add_argument("--scenario", default="scenarios/arm_reach.toml")
    p.add_argument("--baseline-scenario")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--rounds", type=int, default=3)
    a = p.parse_args()
    base, new = [], []
    for r in range(a.rounds):
        b, be = steps(a.baseline, a.baseline_scenario or a.scenario, a.episodes)
        n, ne = steps(a.new, a.scenario, a.episodes)
        base += b
        new += n
        print(f"round {r + 1}: baseline median {statistics.median(b):.2f} ms, new {statistics.median(n):.2f} ms",
              file=sys.stderr)
    mb, mn = statistics.median(base), statistics.median(new)
    print(f"median control step over {len(base)} episodes each: baseline {mb:.2f} ms, new {mn:.2f} ms, "
          f"speed-up {mb / mn:.2f}x")


if __name__ == "__main__":
    main()
