"""Compare two RAWK_FRAME_DIGESTS files (tests/conftest.py): which tests rendered
differently. ``python tests/compare_digests.py BEFORE AFTER [NOISE...]``; tests that differ
between NOISE files (two runs of one commit) are reported apart, as nondeterministic."""
import json
import sys


def load(path):
    with open(path) as f:
        return json.load(f)


def main(before, after, *noise):
    a, b = load(before), load(after)
    unstable = set()
    runs = [load(p) for p in noise]
    for run in runs[1:]:
        unstable |= {t for t in set(runs[0]) | set(run) if runs[0].get(t) != run.get(t)}
    common = sorted(set(a) & set(b))
    differ = [t for t in common if a[t] != b[t] and t not in unstable]
    print(f"{len(common)} tests in both ({sum(len(a[t]) for t in common)} frames); "
          f"{len(set(a) - set(b))} only before, {len(set(b) - set(a))} only after; "
          f"{len(unstable)} nondeterministic between runs of one commit")
    for t in differ:
        print("DIFFERS", t)
    for t in sorted(unstable & set(common)):
        print("unstable", t, "same" if a[t] == b[t] else "differs")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
