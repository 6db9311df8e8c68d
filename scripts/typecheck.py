"""Type-check mimic_core with mypy against mypy-baseline.txt, the errors not fixed yet.

    python scripts/typecheck.py            # fails on an error not in the baseline, or a baseline entry fixed
    python scripts/typecheck.py --update   # rewrite the baseline after fixing some (never to add new ones)

An entry is ``path: message  [code]`` without the line number, so editing a file does not move its entries;
the same entry may appear several times (one per error). The baseline may only shrink: a fixed error must be
taken out of it (``--update``), and ``--update`` refuses while there is a new error.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BASELINE = ROOT / "mypy-baseline.txt"
ERROR = re.compile(r"^(?P<path>[^:]+):\d+(?::\d+)?: error: (?P<message>.*)$")


def current_errors() -> Counter[str]:
    """Run mypy (config: pyproject.toml) and count its errors as baseline entries."""
    proc = subprocess.run(
        [sys.executable, "-m", "mypy", "--no-error-summary", "--no-pretty", "--show-error-codes"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    if proc.returncode not in (0, 1):  # 2: mypy itself failed (bad config, crash)
        sys.exit(f"error: mypy failed (exit {proc.returncode}):\n{proc.stderr or proc.stdout}")
    found: Counter[str] = Counter()
    for line in proc.stdout.splitlines():
        m = ERROR.match(line)
        if m:
            found[f"{m['path']}: {m['message']}"] += 1
    return found


def read_baseline() -> Counter[str]:
    if not BASELINE.is_file():
        return Counter()
    return Counter(line for line in BASELINE.read_text().splitlines() if line.strip())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--update", action="store_true", help="take the fixed errors out of the baseline")
    args = ap.parse_args(argv)
    found, base = current_errors(), read_baseline()
    new, fixed = found - base, base - found
    if new:
        print(f"error: mypy: {sum(new.values())} error(s) not in {BASELINE.name} (fix them; never add them):")
        for entry, n in sorted(new.items()):
            print(f"  {entry}" + (f"  (x{n})" if n > 1 else ""))
        return 1
    if fixed and not args.update:
        print(
            f"error: {BASELINE.name}: {sum(fixed.values())} entr(y/ies) fixed; the baseline may only shrink: run "
            "python scripts/typecheck.py --update"
        )
        return 1
    if args.update:
        BASELINE.write_text("".join(f"{e}\n" for e in sorted(found.elements())))
        print(f"{BASELINE.name}: {sum(found.values())} entries ({sum(fixed.values())} fixed ones taken out)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
