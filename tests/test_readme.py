"""The README's tables of accepted ranges and resource caps are the core's exports.

``python tests/test_readme.py`` rewrites the marked blocks of README.md from
``_core.ranges()`` and ``_core.limits()``; the test fails when they have drifted.
"""

from __future__ import annotations

import re
from pathlib import Path

from uuv_gym import _core

README = Path(__file__).resolve().parents[1] / "README.md"


def _num(x: float) -> str:
    return f"{x:g}"


def ranges_table() -> str:
    """Markdown table of ``_core.ranges()``."""
    rows = ["| field | min | max | unit | note |", "|---|---|---|---|---|"]
    for r in _core.ranges():
        note = str(r["note"]).replace("|", "\\|")
        rows.append(
            f"| `{r['field']}` | {_num(r['min'])} | {_num(r['max'])} | {r['unit']} | {note} |"
        )
    return "\n".join(rows)


def limits_table() -> str:
    """Markdown table of ``_core.limits()``."""
    rows = ["| cap | value |", "|---|---|"]
    for k, v in _core.limits().items():
        rows.append(f"| `{k}` | {v:,} |" if isinstance(v, int) else f"| `{k}` | {v:g} |")
    return "\n".join(rows)


BLOCKS = {"ranges": ranges_table, "limits": limits_table}


def render(text: str) -> str:
    """``text`` with every marked block replaced by the current table."""
    for name, make in BLOCKS.items():
        pat = re.compile(rf"(<!-- {name}:begin -->\n).*?(\n<!-- {name}:end -->)", re.S)
        assert pat.search(text), f"README.md lacks the {name} block"
        text = pat.sub(lambda m: m.group(1) + make() + m.group(2), text)
    return text


def test_readme_tables_are_the_exports() -> None:
    text = README.read_text()
    assert render(text) == text, "README tables drifted: run `python tests/test_readme.py`"


if __name__ == "__main__":
    README.write_text(render(README.read_text()))
