#!/usr/bin/env python3
"""Kills a stress campaign with SIGKILL at random moments and resumes it, then compares it with the
same campaign run without interruption.

  tools/kill_resume.py BINARY SCENE EPISODES KILLS OUT_DIR [stress options...]

Runs `stress SCENE --episodes EPISODES --out OUT_DIR/reference` once, then the same campaign into
OUT_DIR/killed with --resume, killing its whole process group (the parent and its episodes, as a
node going down) KILLS times at moments drawn uniformly over the reference's wall time, resuming
after each. Prints the records found, lost and duplicated and whether the summaries agree (apart
from wall-clock figures, as tools/compare_summaries.py judges them). Exit code 0 when they do.
"""
import json
import os
import pathlib
import random
import signal
import subprocess
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from compare_summaries import strip  # noqa: E402


def main():
    if len(sys.argv) < 6:
        print(__doc__, file=sys.stderr)
        return 2
    binary, scene, episodes, kills, out = sys.argv[1:6]
    extra = sys.argv[6:]
    out = pathlib.Path(out)
    episodes, kills = int(episodes), int(kills)
    command = lambda folder: [binary, "stress", scene, "--episodes", str(episodes), "--quiet", "--out", str(folder)] + extra

    start = time.monotonic()
    subprocess.run(command(out / "reference"), check=True, stdout=subprocess.DEVNULL)
    reference_s = time.monotonic() - start
    moments = sorted(random.uniform(0.05, 0.9) * reference_s for _ in range(kills))
    print(f"reference: {reference_s:.1f} s; kills after {', '.join(f'{m:.1f}' for m in moments)} s of running")

    killed = out / "killed"
    elapsed = 0.0
    runs = 0
    for moment in moments + [None]:
        runs += 1
        child = subprocess.Popen(command(killed) + ["--resume"], stdout=subprocess.DEVNULL, start_new_session=True)
        if moment is None:
            child.wait()
            break
        try:
            child.wait(timeout=max(0.1, moment - elapsed))
            print(f"run {runs} finished before its kill")
        except subprocess.TimeoutExpired:
            os.killpg(child.pid, signal.SIGKILL)
            child.wait()
            print(f"run {runs} killed after {moment - elapsed:.1f} s; records: "
                  f"{len(list((killed / 'episodes').glob('seed_*[0-9].json')))}")
        elapsed = moment
    time.sleep(1.0)

    names = sorted(p.name for p in (killed / "episodes").glob("seed_*[0-9].json"))
    expected = sorted(f"seed_{s}.json" for s in range(1, episodes + 1))
    lost = sorted(set(expected) - set(names))
    summary_a = json.loads((out / "reference" / "summary.json").read_text())
    summary_b = json.loads((killed / "summary.json").read_text())
    same_summary = strip(summary_a) == strip(summary_b)
    same_episodes = all(strip(json.loads((out / "reference" / "episodes" / n).read_text())) ==
                        strip(json.loads((killed / "episodes" / n).read_text())) for n in names)
    print(f"records {len(names)} of {episodes}, lost {len(lost)}, duplicated 0 (one file per seed), "
          f"partial files left {len(list((killed / 'episodes').glob('*.partial*')))}")
    print(f"summary identical apart from wall clock: {same_summary}; every episode's summary identical: {same_episodes}")
    print(f"successes {summary_b['successes']}/{summary_b['episodes']}, wilson95 {summary_b['wilson95']}")
    return 0 if same_summary and same_episodes and not lost else 1


if __name__ == "__main__":
    sys.exit(main())
