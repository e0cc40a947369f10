"""The README's two commands, as the README prints them: ``python3 tools/readme_commands.py 1`` prints the
main job, ``... 2`` the tests. ``.ci/run`` runs what this prints, so CI runs the commands a reader copies.

Each command is the one non-comment line of the ```bash block that follows a ``<!-- command K -->``
marker. Standard library only: CI calls it before any environment exists.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"
_BLOCK = re.compile(r"<!-- command (\d) -->\s*\n```bash\n(.*?)\n```", re.S)


def readme_commands(text: str | None = None) -> dict[int, str]:
    """{1: main job, 2: tests}; a ValueError if the README does not hold exactly these two commands."""
    text = README.read_text(encoding="utf-8") if text is None else text
    found: dict[int, str] = {}
    for number, body in _BLOCK.findall(text):
        lines = [ln.strip() for ln in body.splitlines() if ln.strip() and not ln.strip().startswith("#")]
        if len(lines) != 1 or int(number) in found:
            raise ValueError(f"README: the block after <!-- command {number} --> must hold one command; got {lines}")
        found[int(number)] = lines[0]
    if sorted(found) != [1, 2]:
        raise ValueError(f"README: expected <!-- command 1 --> and <!-- command 2 --> blocks; found {sorted(found)}")
    return found


if __name__ == "__main__":
    try:
        print(readme_commands()[int(sys.argv[1])])
    except (IndexError, KeyError, ValueError) as exc:
        sys.exit(f"usage: readme_commands.py 1|2 ({exc})")
