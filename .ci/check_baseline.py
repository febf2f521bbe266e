"""Compare a checker's findings (read on stdin) with a baseline file that may only shrink.

    mypy | python .ci/check_baseline.py .ci/mypy-baseline.txt
    vulture ... | python .ci/check_baseline.py .ci/vulture-baseline.txt [--update]

Findings are matched without their line numbers ('path: message'), so editing a file does not
move its known findings; each one counts as often as it appears. A finding not in the baseline
fails the check. A baseline entry no longer found is reported (delete it, or run --update, so
the baseline shrinks with the code); --update rewrites the baseline but refuses to grow it.
"""

from __future__ import annotations

import re
import sys
from collections import Counter
from pathlib import Path

# 'path:12: message' or 'path:12:3: message' (mypy, vulture); notes are context, not findings.
_LINE = re.compile(r"^(?P<path>[^:\s]+):\d+(?::\d+)?: (?P<message>.*)$")


def findings(text: str) -> Counter[str]:
    found: Counter[str] = Counter()
    for line in text.splitlines():
        match = _LINE.match(line.strip())
        if match and not match["message"].startswith("note:"):
            message = re.sub(r" \(\d+% confidence\)$", "", match["message"])
            found[f"{match['path']}: {message}"] += 1
    return found


def main(argv: list[str]) -> int:
    baseline_path = Path(argv[1])
    update = "--update" in argv[2:]
    now = findings(sys.stdin.read())
    known = findings_file(baseline_path)
    new = now - known
    gone = known - now
    if new:
        print(f"{sum(new.values())} new finding(s) not in {baseline_path}:", file=sys.stderr)
        for entry in sorted(new.elements()):
            print(f"  {entry}", file=sys.stderr)
        if update:
            print("refusing to --update: the baseline may only shrink", file=sys.stderr)
        return 1
    if gone:
        print(f"{sum(gone.values())} baseline finding(s) are fixed: ", file=sys.stderr)
        for entry in sorted(gone.elements()):
            print(f"  {entry}", file=sys.stderr)
        if update:
            write(baseline_path, now)
            print(f"{baseline_path} updated ({sum(now.values())} left)", file=sys.stderr)
        else:
            print(f"  remove them from {baseline_path} (or run with --update)", file=sys.stderr)
    print(f"{baseline_path.name}: {sum(now.values())} known finding(s), none new")
    return 0


def findings_file(path: Path) -> Counter[str]:
    if not path.exists():
        return Counter()
    lines = [line for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]
    return Counter(line for line in lines if not line.startswith("#"))


def write(path: Path, found: Counter[str]) -> None:
    header = "# Known findings (path: message, no line numbers); this list may only shrink.\n"
    path.write_text(header + "".join(f"{e}\n" for e in sorted(found.elements())), "utf-8")


if __name__ == "__main__":
    sys.exit(main(sys.argv))
