"""Smoke test of an installed uuv-gym (the wheel), run by scripts/build_wheels.sh in a
fresh virtualenv of every CPython it tests and by tests/test_wheel.py.

Usage::

    python scripts/wheel_smoke.py [--expect-abi3] [--fingerprint FILE]

Checks, each printed as one line (``ok`` or ``FAIL`` with the reason):

- ``install``: ``uuv_gym`` is imported from this environment's ``sys.prefix`` (an
  installed wheel, not a source tree or an editable install); with ``--expect-abi3`` its
  native module must be the stable-ABI build ``_core.abi3.so``.
- ``imports``: every module of the package imports; a module whose optional dependency
  (matplotlib, stable-baselines3, Ray, ...) is not installed is listed as skipped, any
  other missing module (such as a standard-library module this Python lacks) fails.
- ``simulate``: the paper's Case 1 with OPSMC+DO for 3000 s runs to the end with finite
  metrics, and a 300-s run agrees with the NumPy reference implementation of SPEC.md to
  1e-6 relative in every metric (the tolerance of the SPEC cross-check).
- ``env``: ``gym.make("uuv_gym/TrackResidual-v0")`` passes Gymnasium's ``check_env`` and
  steps with zero actions.
- ``make_vec``: ``gym.make_vec`` returns the native vector env; with 8 envs on 2 threads
  its reset and 3 zero-action steps equal 8 single envs seeded 0..7 bitwise, and a
  pickled copy continues bitwise like the original.
- ``bench``: ``uuv-gym bench`` on a 4-episode, 60-s suite read from a TOML file (the
  ``tomllib``/``tomli`` path) with ``smc_do``, ``opsmc_do`` and ``--policy zero``; the
  zero policy's per-episode metrics equal ``opsmc_do``'s exactly.

``--fingerprint FILE`` writes the exact numbers (metrics as ``float.hex``, SHA-256 of
the observations and of ``results.json`` without its ``versions`` entry) as JSON, so
that the runs under different Pythons can be compared for bitwise equality.
Exit status 0 when every check passed, 1 otherwise.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import importlib
import io
import json
import math
import os
import pickle
import pkgutil
import sys
import tempfile
import time
import traceback
import warnings
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

# Top-level modules of the optional extras (pyproject.toml); a package module that needs
# one of them is skipped in the import check when it is not installed.
OPTIONAL_MODULES = frozenset(
    {
        "matplotlib",
        "stable_baselines3",
        "sbx",
        "jax",
        "flax",
        "optax",
        "torch",
        "ray",
        "rliable",
        "arch",
        "pandas",
        "scipy",
        "rl_zoo3",
        "rich",
        "requests",
        "yaml",
    }
)

ENV_ID = "uuv_gym/TrackResidual-v0"
N_VEC = 8
VEC_THREADS = 2
VEC_STEPS = 3
REFERENCE_RTOL = 1e-6
REFERENCE_DURATION = 300.0

BENCH_TOML = """\
name = "wheel-smoke"
description = "Four short helix and sinusoid episodes under Gauss-Markov disturbances."

[[group]]
name = "smoke"
episodes = 4
seed = 7
duration = 60

[group.env]
path = ["helix", "sinusoid"]
disturbance = ["gauss-markov"]
disturbance_scale = [0.5, 1.5]
perturbation = 0.1
"""


class SmokeFailure(Exception):
    """A smoke check found something wrong (the message says what)."""


def require(condition: bool, message: str) -> None:
    """Raise :class:`SmokeFailure` with ``message`` unless ``condition`` holds."""
    if not condition:
        raise SmokeFailure(message)


def sha256_arrays(arrays: Sequence[Any]) -> str:
    """SHA-256 over the dtype, shape and bytes of each array, in order."""
    import numpy as np

    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def check_install(expect_abi3: bool, fp: dict[str, Any]) -> str:
    """Where the package and its native module come from."""
    import uuv_gym
    from uuv_gym import _core

    package_dir = Path(uuv_gym.__file__).resolve().parent
    require(
        package_dir.is_relative_to(Path(sys.prefix).resolve()),
        f"uuv_gym imported from {package_dir}, not from this environment ({sys.prefix}): "
        "a source tree or an editable install, not the installed wheel",
    )
    core_file = Path(str(_core.__file__))
    require(
        not expect_abi3 or core_file.name == "_core.abi3.so",
        f"native module {core_file.name}: expected the stable-ABI build _core.abi3.so",
    )
    import gymnasium
    import numpy

    fp["core_file"] = core_file.name
    fp["numpy"] = numpy.__version__
    fp["gymnasium"] = gymnasium.__version__
    return (
        f"uuv_gym {uuv_gym.__version__} from {package_dir}, "
        f"{core_file.name}; numpy {numpy.__version__}, gymnasium {gymnasium.__version__}"
    )


def check_imports(fp: dict[str, Any]) -> str:
    """Import every module of the package; optional dependencies may be missing."""
    import uuv_gym

    imported: list[str] = []
    skipped: list[str] = []
    for info in pkgutil.walk_packages(uuv_gym.__path__, prefix="uuv_gym."):
        try:
            importlib.import_module(info.name)
        except ModuleNotFoundError as exc:
            top = (exc.name or "").split(".")[0]
            require(
                top in OPTIONAL_MODULES,
                f"{info.name}: module {exc.name!r} not found (not an optional dependency)",
            )
            skipped.append(f"{info.name} ({top})")
        else:
            imported.append(info.name)
    require(len(imported) > 10, f"only {len(imported)} modules imported: {imported}")
    fp["modules_imported"] = sorted(imported)
    note = f"; skipped without optional deps: {', '.join(skipped)}" if skipped else ""
    return f"{len(imported)} modules{note}"


def check_simulate(fp: dict[str, Any]) -> str:
    """A full paper run, and a shorter one against the NumPy reference."""
    import numpy as np

    import uuv_gym
    from uuv_gym._numpy_reference import simulate_reference

    r = uuv_gym.simulate("paper-line", "opsmc_do")
    require(not r.diverged, "paper-line/opsmc_do diverged")
    require(r.state.shape == (30000, 8), f"state shape {r.state.shape}, expected (30000, 8)")
    require(
        all(math.isfinite(v) for v in r.metrics.values()), f"non-finite metrics {r.metrics}"
    )
    require(bool(np.isfinite(r.state).all()), "non-finite state in the recorded run")
    fp["simulate_metrics"] = {k: float(v).hex() for k, v in sorted(r.metrics.items())}
    fp["simulate_state_sha256"] = sha256_arrays([r.state, r.tau])

    core = uuv_gym.simulate("paper-line", "opsmc_do", t_final=REFERENCE_DURATION)
    ref = simulate_reference("paper-line", "opsmc_do", t_final=REFERENCE_DURATION)
    worst = 0.0
    for key, val in ref["metrics"].items():
        other = core.metrics[key]
        rel = abs(val - other) / max(abs(other), 1e-300)
        worst = max(worst, rel)
        require(
            rel <= REFERENCE_RTOL,
            f"metric {key}: core {other!r}, NumPy reference {val!r} ({rel:.2e} relative)",
        )
    return (
        f"iae_ye {r.metrics['iae_ye']:.6f} m s; {REFERENCE_DURATION:.0f}-s run vs NumPy "
        f"reference: {worst:.1e} relative"
    )


def check_env(fp: dict[str, Any]) -> str:
    """gym.make, Gymnasium's env checker and a few zero-action steps."""
    import gymnasium as gym
    import numpy as np
    from gymnasium.utils.env_checker import check_env as gym_check_env

    env = gym.make(ENV_ID)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped, skip_render_check=True)
    messages = sorted({str(w.message) for w in caught})
    require(not messages, f"check_env warned: {messages}")
    obs, _ = env.reset(seed=0)
    require(env.observation_space.contains(obs), "reset observation outside observation_space")
    rewards = []
    for _ in range(5):
        action = np.zeros_like(env.action_space.sample())
        obs, reward, terminated, truncated, _ = env.step(action)
        require(env.observation_space.contains(obs), "step observation outside observation_space")
        require(math.isfinite(float(reward)), f"non-finite reward {reward!r}")
        rewards.append(float(reward))
        if terminated or truncated:
            break
    env.close()
    fp["env_rewards"] = [x.hex() for x in rewards]
    return f"{ENV_ID}: check_env passed, {len(rewards)} steps, obs shape {obs.shape}"


def check_make_vec(fp: dict[str, Any]) -> str:
    """The native vector env equals single envs bitwise, also after a pickle round trip."""
    import gymnasium as gym
    import numpy as np

    from uuv_gym import vector

    venv = gym.make_vec(ENV_ID, num_envs=N_VEC, num_threads=VEC_THREADS)
    require(
        isinstance(venv, vector.TrackResidualVectorEnv),
        f"make_vec returned {type(venv).__name__}, expected the native TrackResidualVectorEnv",
    )
    singles = [gym.make(ENV_ID) for _ in range(N_VEC)]
    obs, _ = venv.reset(seed=0)
    single_obs = np.stack([e.reset(seed=i)[0] for i, e in enumerate(singles)])
    require(
        np.array_equal(obs, single_obs), "reset(seed=0): env i differs from a single env seeded i"
    )
    action = np.zeros_like(venv.action_space.sample())
    seen = [obs]
    copy = None
    for step in range(VEC_STEPS):
        if step == 1:
            copy = pickle.loads(pickle.dumps(venv))
        obs, reward, terminated, truncated, _ = venv.step(action)
        outs = [e.step(action[i]) for i, e in enumerate(singles)]
        require(
            np.array_equal(obs, np.stack([o[0] for o in outs])),
            f"step {step}: vector observations differ from the single envs'",
        )
        require(
            np.array_equal(reward, np.array([o[1] for o in outs], dtype=reward.dtype)),
            f"step {step}: vector rewards differ from the single envs'",
        )
        seen += [obs, reward, terminated, truncated]
    assert copy is not None
    for step in range(1, VEC_STEPS):
        obs_c = copy.step(action)[0]
        require(
            np.array_equal(obs_c, seen[1 + 4 * step]),
            f"step {step}: the pickled copy's observations differ from the original's",
        )
    venv.close()
    copy.close()
    for e in singles:
        e.close()
    fp["vector_sha256"] = sha256_arrays(seen)
    return (
        f"{type(venv).__name__}, {N_VEC} envs x {VEC_THREADS} threads: equals single envs "
        "and its pickled copy"
    )


def check_bench(workdir: Path, fp: dict[str, Any]) -> str:
    """One bench group from a TOML suite; the zero policy equals opsmc_do exactly."""
    from uuv_gym.commands.cli import main as cli_main

    (workdir / "smoke.toml").write_text(BENCH_TOML)
    out = workdir / "bench"
    # Relative paths, so that results.json (which records the command) does not depend on
    # the temporary directory.
    args = [
        "bench",
        "--suite",
        "smoke.toml",
        "--controllers",
        "smc_do,opsmc_do",
        "--policy",
        "zero",
        "--no-plots",
        "--no-progress",
        "--out",
        "bench",
    ]
    log = io.StringIO()
    cwd = os.getcwd()
    os.chdir(workdir)
    try:
        with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
            status = cli_main(args)
    finally:
        os.chdir(cwd)
    require(
        status in (0, None),
        f"uuv-gym {' '.join(args)} exited with {status}; output:\n{log.getvalue()}",
    )
    for name in ("results.json", "results.csv", "results.md"):
        require((out / name).is_file(), f"bench wrote no {name}")
    results = json.loads((out / "results.json").read_text())
    (group,) = results["groups"]
    runs = {run["controller"]: run for run in group["runs"]}
    require(set(runs) == {"smc_do", "opsmc_do", "zero"}, f"bench runs {sorted(runs)}")
    episodes = runs["opsmc_do"]["episodes"]
    require(len(episodes["seed"]) == 4, f"{len(episodes['seed'])} episodes, expected 4")
    for key in ("iae_xe", "iae_ye", "iae_ze", "isv_tau_u", "isv_tau_r", "isv_tau_w"):
        require(
            runs["zero"]["episodes"][key] == episodes[key],
            f"bench: zero policy's {key} differs from opsmc_do's",
        )
    results.pop("versions")
    blob = json.dumps(results, sort_keys=True).encode()
    fp["bench_sha256"] = hashlib.sha256(blob).hexdigest()
    iae = sum(episodes["iae_ye"]) / len(episodes["iae_ye"])
    return (
        f"group {group['name']}: 3 controllers x 4 episodes, mean IAE y_e (opsmc_do) "
        f"{iae:.3f} m s"
    )


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run every check; print one line each; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--expect-abi3", action="store_true", help="require the native module _core.abi3.so"
    )
    parser.add_argument("--fingerprint", type=Path, help="write the exact numbers here (JSON)")
    args = parser.parse_args(argv)

    fp: dict[str, Any] = {"python": sys.version.split()[0]}
    failures = 0
    with tempfile.TemporaryDirectory(prefix="uuv-wheel-smoke-") as tmp:
        checks: list[tuple[str, Callable[[], str]]] = [
            ("install", lambda: check_install(args.expect_abi3, fp)),
            ("imports", lambda: check_imports(fp)),
            ("simulate", lambda: check_simulate(fp)),
            ("env", lambda: check_env(fp)),
            ("make_vec", lambda: check_make_vec(fp)),
            ("bench", lambda: check_bench(Path(tmp), fp)),
        ]
        for name, check in checks:
            start = time.perf_counter()
            try:
                detail = check()
            except SmokeFailure as exc:
                failures += 1
                print(f"FAIL {name}: {exc}", flush=True)
            except Exception:  # a crash is a failure of this check; keep going
                failures += 1
                print(f"FAIL {name}: unexpected error\n{traceback.format_exc()}", flush=True)
            else:
                print(f"ok   {name} ({time.perf_counter() - start:.2f} s): {detail}", flush=True)
    if args.fingerprint is not None:
        args.fingerprint.write_text(json.dumps(fp, indent=1, sort_keys=True) + "\n")
    verdict = "passed" if not failures else f"{failures} failed"
    print(f"wheel smoke, Python {fp['python']}: {verdict}")
    return 0 if failures == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
