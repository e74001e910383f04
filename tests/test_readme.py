"""The generated tables of the README and of ``docs/`` are what the code gives now, and
their relative links resolve.

Each marked block ``<!-- NAME:begin -->`` ... ``<!-- NAME:end -->`` of a file in
:data:`FILES` is regenerated here: the accepted ranges and resource caps from
``_core.ranges()`` and ``_core.limits()`` (``docs/configuration.md``), and the paper
table from ``uuv-gym reproduce``'s own functions (the README and
``docs/reproducing.md``). The test fails when a block has drifted;
``python tests/test_readme.py`` rewrites every block in place.

(The bench tables of ``docs/bench.md`` need the bench runs of ``baselines/evaluate.py``;
``baselines/readme_tables.py`` rewrites them.)
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Optional

import pytest

from uuv_gym import _core
from uuv_gym.commands.reproduce import (
    PAPER_T_FINAL,
    build_report,
    format_markdown,
    run_experiments,
)

ROOT = Path(__file__).resolve().parents[1]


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


@lru_cache(maxsize=1)
def paper_tables() -> str:
    """The tables of ``uuv-gym reproduce``'s results.md (both paper cases x the three
    controllers beside the paper's Tables 1 and 2), each under its case's name."""
    report = build_report(run_experiments(), PAPER_T_FINAL)
    out: list[str] = []
    heading: Optional[str] = None
    for line in format_markdown(report).splitlines():
        if line.startswith("## "):
            heading = line[3:].strip()
        elif line.startswith("|"):
            if heading is not None:  # the first row of a case's table
                out += ([""] if out else []) + [f"**{heading}**", ""]
                heading = None
            out.append(line)
    return "\n".join(out)


#: Block name -> the function that writes its content.
TABLES: dict[str, Callable[[], str]] = {
    "ranges": ranges_table,
    "limits": limits_table,
    "paper": paper_tables,
}
#: File (relative to the repository) -> the blocks it holds.
FILES: dict[str, tuple[str, ...]] = {
    "README.md": ("paper",),
    "docs/reproducing.md": ("paper",),
    "docs/configuration.md": ("ranges", "limits"),
}


def render(text: str, blocks: tuple[str, ...], name: str = "the file") -> str:
    """``text`` with each of ``blocks`` replaced by the current table."""
    for block in blocks:
        pat = re.compile(rf"(<!-- {block}:begin -->\n).*?(<!-- {block}:end -->)", re.S)
        assert pat.search(text), f"{name} lacks the {block} block"
        table = TABLES[block]()
        text = pat.sub(lambda m: m.group(1) + table + "\n" + m.group(2), text)
    return text


@pytest.mark.parametrize("name", sorted(FILES))
def test_tables_are_the_exports(name: str) -> None:
    text = (ROOT / name).read_text(encoding="utf-8")
    assert render(text, FILES[name], name) == text, (
        f"the tables of {name} drifted: run `python tests/test_readme.py`"
    )


def _documents() -> list[Path]:
    return [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]


@pytest.mark.parametrize("doc", _documents(), ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(doc: Path) -> None:
    """Every relative link and image of the README, the changelog and the docs names a
    file of the repository (anchors are not checked; links outside it are not allowed)."""
    text = re.sub(r"```.*?```", "", doc.read_text(encoding="utf-8"), flags=re.S)
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        path = (doc.parent / target.split("#", 1)[0]).resolve()
        assert path.is_relative_to(ROOT), f"{doc.name}: {target} is outside the repository"
        assert path.exists(), f"{doc.name}: {target} does not exist"


def test_readme_is_a_front_door() -> None:
    """The README stays short, names the two commands and links every docs page."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 300
    assert "bash scripts/reproduce.sh" in text and "bash scripts/test.sh" in text
    for page in sorted((ROOT / "docs").glob("*.md")):
        assert f"](docs/{page.name})" in text, f"the README does not link docs/{page.name}"


def test_quick_tour_runs() -> None:
    """The README's quick tour runs as it stands and does what its comments say: the
    paper run's numbers, and one PPO update of 2048 steps."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("stable_baselines3")
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Quick tour"):]
    block = re.search(r"```python\n(.*?)```", section, re.S)
    assert block is not None
    ns: dict[str, Any] = {}
    threads = torch.get_num_threads()
    try:
        exec(compile(block.group(1), "README:quick tour", "exec"), ns)
    finally:
        torch.set_num_threads(threads)
        for name in ("env", "venv", "sb3_env"):
            if name in ns:
                ns[name].close()
    r = ns["r"]
    assert r.state.shape == (30000, 8) and not r.diverged
    assert f"{r.metrics['iae_ye']:.2f}" == "43440.78"
    assert ns["model"].num_timesteps == 2048


if __name__ == "__main__":
    for name, blocks in FILES.items():
        path = ROOT / name
        path.write_text(render(path.read_text(encoding="utf-8"), blocks, name),
                        encoding="utf-8")
