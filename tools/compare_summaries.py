#!/usr/bin/env python3
"""Compares two sets of episode summaries written by tools/behaviour.sh, ignoring wall-clock figures.

A redesign keeps behaviour when every fixed-seed summary is identical apart from how long things
took (wall time, real-time factor, per-stage milliseconds) and every stress seed has the same
outcome. Usage: compare_summaries.py BEFORE_DIR AFTER_DIR. Exit code 0 when they agree, 1 otherwise.
"""
import json
import math
import pathlib
import sys

# Keys whose values are wall-clock measurements (or depend on the machine), not behaviour.
TIMING_KEYS = {
    "wall_time_s", "real_time_factor", "render_ms_per_frame_median", "physics_us_per_step_median",
    "ms_per_frame", "control_ms_per_tick", "carry_plan_ms", "renderer", "episodes_per_minute",
    "control_ms_per_tick_p95", "wall_s", "eta_s", "stages", "stages_ms", "episode_wall_time_s",
}


def strip(value):
    """The summary without its timing keys."""
    if isinstance(value, dict):
        return {k: strip(v) for k, v in value.items() if k not in TIMING_KEYS}
    if isinstance(value, list):
        return [strip(v) for v in value]
    return value


def differences(a, b, path=""):
    """Every JSON pointer where a and b differ (floats compared exactly: the runs are deterministic)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key not in a or key not in b:
                yield f"{path}/{key}: only in {'after' if key in b else 'before'}"
            else:
                yield from differences(a[key], b[key], f"{path}/{key}")
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            yield f"{path}: {len(a)} entries before, {len(b)} after"
        for i, (x, y) in enumerate(zip(a, b)):
            yield from differences(x, y, f"{path}/{i}")
    elif isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return
    elif a != b:
        yield f"{path}: {a!r} before, {b!r} after"


def outcome(summary):
    return (summary.get("success"), summary.get("failure"))


def main(before_dir, after_dir):
    before_dir, after_dir = pathlib.Path(before_dir), pathlib.Path(after_dir)
    agree = True
    # Fixed seeds: the whole summary, timing aside.
    for before in sorted((before_dir / "fixed").glob("*.json")):
        after = after_dir / "fixed" / before.name
        if not after.exists():
            print(f"fixed/{before.name}: missing after")
            agree = False
            continue
        diff = list(differences(strip(json.loads(before.read_text())), strip(json.loads(after.read_text()))))
        print(f"fixed/{before.name}: {'identical' if not diff else f'{len(diff)} differences'}")
        for d in diff[:20]:
            print(f"    {d}")
        agree = agree and not diff
    # Stress: the outcome of every seed, and its whole summary.
    for scene in sorted(p for p in (before_dir / "stress").glob("*") if p.is_dir()):
        same_outcome, same_summary, total = 0, 0, 0
        for before in sorted((scene / "episodes").glob("seed_*.json")):
            after = after_dir / "stress" / scene.name / "episodes" / before.name
            total += 1
            if not after.exists():
                print(f"stress/{scene.name}/{before.name}: missing after")
                continue
            a, b = json.loads(before.read_text()), json.loads(after.read_text())
            if outcome(a) == outcome(b):
                same_outcome += 1
            else:
                print(f"stress/{scene.name}/{before.name}: {outcome(a)} before, {outcome(b)} after")
            if not list(differences(strip(a), strip(b))):
                same_summary += 1
        print(f"stress/{scene.name}: same outcome {same_outcome}/{total}, identical summary {same_summary}/{total}")
        agree = agree and same_summary == total
    return 0 if agree else 1


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1], sys.argv[2]))
