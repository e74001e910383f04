"""The wheel: ``pip wheel .`` builds the one ``cp310-abi3`` wheel, and
``scripts/wheel_smoke.py`` passes with it installed into a fresh virtualenv of the Python
that runs the tests (CI's). The full multi-Python run is ``scripts/build_wheels.sh``.

The fresh virtualenv gets the wheel alone (``--no-deps --no-index``); numpy, gymnasium
and tqdm come from the test environment's site-packages through a ``.pth`` file, so the
test needs no network beyond what ``pip wheel`` needs for maturin. Paths listed in a
``.pth`` file are appended to ``sys.path`` without processing the ``.pth`` files in them,
so an editable install of the test environment does not leak in, and the wheel's own
site-packages comes first; the smoke test checks that ``uuv_gym`` is imported from the
fresh environment. After ``scripts/setup.sh`` (an editable build by the same maturin and
interpreter) cargo's cache makes the build a matter of seconds; from a cold cache it is
a full release build (1-2 min on two cores).

Two static checks need no build: the supported range of CPythons is the same in
Cargo.toml, pyproject.toml and scripts/build_wheels.sh, and the package uses no
3.11-only standard-library name without a version guard (CI runs 3.11 only, so this
catches the usual 3.10 break, ``import tomllib``, before build_wheels.sh would).
"""

from __future__ import annotations

import ast
import os
import re
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
SMOKE = ROOT / "scripts" / "wheel_smoke.py"
CHECKS = ("install", "imports", "simulate", "env", "make_vec", "bench")
NEWEST_TESTED = (3, 13)
# Standard-library names from Python 3.11 on that the package might reach for; on 3.10
# (the oldest supported) each needs a version guard or a fallback. The complete check is
# scripts/build_wheels.sh, which imports every module under CPython 3.10.
NEW_MODULES = {"tomllib": "tomli"}
NEW_NAMES = {
    "typing": {
        "Self", "LiteralString", "Never", "assert_never", "reveal_type",
        "dataclass_transform", "Required", "NotRequired", "TypeVarTuple", "Unpack",
        "assert_type", "get_overloads", "clear_overloads",
    },
    "enum": {"StrEnum", "ReprEnum", "verify", "member", "nonmember", "global_enum"},
    "datetime": {"UTC"},
    "hashlib": {"file_digest"},
}


def _env() -> dict[str, str]:
    """The caller's environment without anything that redirects imports."""
    env = dict(os.environ)
    for key in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP", "PYTHONUSERBASE"):
        env.pop(key, None)
    env["PYTHONNOUSERSITE"] = "1"
    return env


def _run(
    args: list[str], cwd: Path, timeout: float, **env: str
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        args,
        cwd=cwd,
        env={**_env(), **env},
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The wheel `pip wheel .` builds from this source tree."""
    out = tmp_path_factory.mktemp("wheel")
    p = _run(
        [
            sys.executable, "-m", "pip", "wheel", "--no-deps", "--disable-pip-version-check",
            "--quiet", "--wheel-dir", str(out), str(ROOT),
        ],
        cwd=ROOT,
        timeout=1800,
    )
    assert p.returncode == 0, f"pip wheel . failed:\n{p.stdout[-4000:]}\n{p.stderr[-4000:]}"
    wheels = sorted(out.glob("*.whl"))
    assert len(wheels) == 1, f"pip wheel . wrote {[w.name for w in wheels]}"
    return wheels[0]


@pytest.fixture(scope="module")
def wheel_python(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The interpreter of a fresh virtualenv holding the wheel (and, via .pth, its deps)."""
    venv = tmp_path_factory.mktemp("venv") / "env"
    p = _run(
        [sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=venv.parent, timeout=300
    )
    assert p.returncode == 0, f"venv failed:\n{p.stderr}"
    python = venv / "bin" / "python"
    purelib = _run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
        cwd=venv.parent,
        timeout=60,
    ).stdout.strip()
    deps = [d for d in site.getsitepackages() if Path(d).is_dir()]
    (Path(purelib) / "uuv-gym-test-deps.pth").write_text("\n".join(deps) + "\n")
    p = _run(
        [
            sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps",
            "--no-index", "--disable-pip-version-check", "--quiet", str(wheel),
        ],
        cwd=venv.parent,
        timeout=600,
    )
    assert p.returncode == 0, f"pip install of {wheel.name} failed:\n{p.stdout}\n{p.stderr}"
    return python


def test_wheel_is_the_abi3_wheel(wheel: Path) -> None:
    """One cp310-abi3 wheel whose only native module is _core.abi3.so."""
    m = re.fullmatch(r"uuv_gym-[^-]+-(?P<py>[^-]+)-(?P<abi>[^-]+)-(?P<plat>[^-]+)\.whl", wheel.name)
    assert m, f"unexpected wheel name {wheel.name}"
    assert (m["py"], m["abi"]) == ("cp310", "abi3"), wheel.name
    assert m["plat"].endswith(("x86_64", "aarch64")), wheel.name
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        native = [n for n in names if n.endswith((".so", ".pyd", ".dylib"))]
        assert native == ["uuv_gym/_core.abi3.so"], native
        (meta_name,) = [n for n in names if n.endswith(".dist-info/METADATA")]
        meta = z.read(meta_name).decode()
    assert "Requires-Python: >=3.10" in meta.splitlines()
    tomli = re.compile(r"Requires-Dist: tomli\b.*;\s*python(_full)?_version\s*<\s*['\"]3\.11")
    assert any(
        tomli.match(line) for line in meta.splitlines()
    ), "the wheel lacks the tomli dependency for Python 3.10"


def test_smoke_in_fresh_virtualenv(wheel_python: Path, tmp_path: Path) -> None:
    """simulate, gym.make, make_vec and one bench group work from the installed wheel."""
    p = _run([str(wheel_python), str(SMOKE), "--expect-abi3"], cwd=tmp_path, timeout=600)
    assert p.returncode == 0, f"wheel smoke failed:\n{p.stdout}\n{p.stderr}"
    for check in CHECKS:
        assert re.search(rf"^ok +{check} ", p.stdout, re.M), f"no 'ok {check}' in:\n{p.stdout}"


def test_smoke_rejects_the_source_tree(tmp_path: Path) -> None:
    """The smoke test fails when uuv_gym comes from a source tree, not an installed wheel."""
    p = _run(
        [sys.executable, str(SMOKE), "--expect-abi3"],
        cwd=tmp_path,
        timeout=600,
        PYTHONPATH=str(ROOT),
    )
    assert p.returncode == 1, f"expected exit status 1:\n{p.stdout}\n{p.stderr}"
    assert re.search(r"^FAIL install: ", p.stdout, re.M), p.stdout


def test_supported_pythons_agree() -> None:
    """pyo3's abi3 floor, requires-python, the classifiers and the versions
    scripts/build_wheels.sh tests by default name the same range of CPythons."""
    cargo = tomllib.loads((ROOT / "Cargo.toml").read_text())
    features = cargo["features"]["python"]
    floors = [f.split("abi3-py", 1)[1] for f in features if "abi3-py" in f]
    assert len(floors) == 1, f"the python feature names {floors} abi3 floors"
    oldest = (3, int(floors[0][1:]))
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["requires-python"] == f">={oldest[0]}.{oldest[1]}"
    versions = sorted(
        tuple(int(x) for x in c.rsplit(" :: ", 1)[1].split("."))
        for c in project["classifiers"]
        if re.fullmatch(r"Programming Language :: Python :: 3\.\d+", c)
    )
    expected = [(3, minor) for minor in range(oldest[1], NEWEST_TESTED[1] + 1)]
    assert versions == expected, f"classifiers {versions}, expected {expected}"
    script = (ROOT / "scripts" / "build_wheels.sh").read_text()
    m = re.search(r'^pythons="([^"]+)"$', script, re.M)
    assert m, "build_wheels.sh lacks its default pythons"
    assert m[1].split() == [f"{a}.{b}" for a, b in expected]


def _guarded(node: ast.AST, parents: dict[ast.AST, ast.AST]) -> bool:
    """Whether ``node`` sits under ``if sys.version_info ...``/``if TYPE_CHECKING`` or in
    a ``try`` with an ``ImportError`` handler."""
    child, parent = node, parents.get(node)
    while parent is not None:
        if isinstance(parent, ast.If) and child in parent.body:
            test = ast.unparse(parent.test)
            if "version_info" in test or "TYPE_CHECKING" in test:
                return True
        if isinstance(parent, ast.Try) and child in parent.body:
            names = {ast.unparse(h.type) for h in parent.handlers if h.type is not None}
            if names & {"ImportError", "ModuleNotFoundError"}:
                return True
        child, parent = parent, parents.get(parent)
    return False


def test_package_avoids_unguarded_python311_names() -> None:
    """The installed package runs on CPython 3.10: no unguarded 3.11-only imports."""
    found = []
    for path in sorted((ROOT / "uuv_gym").rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        parents = {c: n for n in ast.walk(tree) for c in ast.iter_child_nodes(n)}
        for node in ast.walk(tree):
            where = f"{path.relative_to(ROOT)}:{getattr(node, 'lineno', '?')}"
            if type(node).__name__ == "TryStar":
                found.append(f"{where}: except* (Python 3.11)")
            if isinstance(node, ast.Import):
                mods = [a.name.split(".")[0] for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                mods = [node.module.split(".")[0]]
                new = NEW_NAMES.get(node.module, set()) & {a.name for a in node.names}
                if new and not _guarded(node, parents):
                    found.append(f"{where}: from {node.module} import {sorted(new)} (3.11+)")
            else:
                continue
            for mod in mods:
                if mod in NEW_MODULES and not _guarded(node, parents):
                    found.append(
                        f"{where}: import {mod} (3.11+; on 3.10 use {NEW_MODULES[mod]} "
                        "under a sys.version_info guard)"
                    )
    assert not found, "3.11-only names used without a guard:\n" + "\n".join(found)
