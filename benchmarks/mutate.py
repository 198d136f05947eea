"""Mutation testing (``make mutate``): mutmut 3 on the planner core, outside the working tree.

mutmut names mutants after the file path, while the code installs under ``ofs_mission`` through
``[tool.setuptools] package-dir``. So the packages are staged as ``mutants/src/ofs_mission/...`` (the
installed layout), with the tests, README and examples next to them, and mutmut runs there (its own
copy is ``mutants/mutants/``): the working tree is never mutated. Prints surviving mutants per file.

    python benchmarks/mutate.py [--max-children N] [--only PATTERN ...]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STAGE = ROOT / "mutants"
# the planner core: geometry, the planner, the battery split and the MAVLink items
TARGETS = ["src/ofs_mission/geo/*", "src/ofs_mission/survey.py", "src/ofs_mission/sorties.py",
           "src/ofs_mission/adapters/mavlink/items.py"]
# the fast tests that exercise them (mutmut runs, per mutant, only those that reach the mutated function)
TESTS = ["tests/geo", "tests/ofs_mission/test_sorties_flight_time.py", "tests/ofs_mission/test_mission_model.py",
         "tests/adapters/test_mavlink_items.py", "tests/adapters/test_mavlink_speeds.py",
         "tests/adapters/test_qgc_files.py", "tests/sitl/test_dryrun_kinematic.py",
         "-m", "not slow and not network", "-p", "no:randomly"]
IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc")


def stage(only: list[str]) -> None:
    """Copy the packages into the installed layout and write mutmut's configuration."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    package_dir = project["tool"]["setuptools"].get("package-dir", {})
    if STAGE.exists():
        shutil.rmtree(STAGE)
    src = STAGE / "src"
    for package in project["tool"]["setuptools"]["packages"]:
        origin = _source_dir(package, package_dir)
        target = src / package.replace(".", "/")
        target.mkdir(parents=True, exist_ok=True)
        for f in origin.iterdir():  # sub-packages are listed (and copied) on their own
            if f.is_file():
                shutil.copy2(f, target / f.name)
            elif f.is_dir() and not (f / "__init__.py").exists() and f.name != "__pycache__":
                shutil.copytree(f, target / f.name, ignore=IGNORE)  # data folders (schemas, …)
    shutil.copytree(ROOT / "tests", STAGE / "tests", ignore=IGNORE)
    shutil.copytree(ROOT / "examples", STAGE / "examples", ignore=IGNORE)
    shutil.copy2(ROOT / "README.md", STAGE / "README.md")
    config = {"source_paths": ["src/ofs_mission"], "only_mutate": only, "also_copy": ["README.md", "examples/"],
              "pytest_add_cli_args_test_selection": TESTS, "use_git_change_detection": False}
    toml = "\n".join(f"{k} = {json.dumps(v)}" for k, v in config.items())
    pytest_section = (ROOT / "pyproject.toml").read_text().split("[tool.pytest.ini_options]", 1)[1]
    pytest_section = pytest_section.split("\n[", 1)[0]
    (STAGE / "pyproject.toml").write_text(f"[tool.pytest.ini_options]{pytest_section}\n\n[tool.mutmut]\n{toml}\n")


def _source_dir(package: str, package_dir: dict[str, str]) -> Path:
    """Where ``package`` lives in the working tree (the longest ``package-dir`` prefix decides)."""
    keys = [k for k in package_dir if package == k or package.startswith(k + ".")]
    if not keys:
        return ROOT / package.replace(".", "/")
    k = max(keys, key=len)
    return ROOT / package_dir[k] / package[len(k):].lstrip(".").replace(".", "/")


def summary() -> dict[str, dict[str, int]]:
    """Mutant outcomes per source file, from mutmut's result files."""
    from mutmut.stats import status_by_exit_code

    out: dict[str, dict[str, int]] = {}
    for meta in sorted((STAGE / "mutants" / "src").rglob("*.py.meta")):
        codes = json.loads(meta.read_text()).get("exit_code_by_key", {})
        name = str(meta.relative_to(STAGE / "mutants" / "src"))[: -len(".meta")]
        counts: dict[str, int] = {}
        for code in codes.values():
            key = status_by_exit_code[code]
            counts[key] = counts.get(key, 0) + 1
        out[name] = counts
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-children", type=int, default=2)
    parser.add_argument("--only", nargs="*", default=TARGETS, help="mutmut only_mutate globs (under src/)")
    parser.add_argument("--report-only", action="store_true", help="print the last run's table")
    args = parser.parse_args()
    if not args.report_only:
        stage(args.only)
        env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
        subprocess.run([sys.executable, "-m", "mutmut", "run", "--max-children", str(args.max_children)],
                       cwd=STAGE, env=env, check=False)
    table = summary()
    kinds = sorted({k for c in table.values() for k in c})
    print(f"{'file':48s} " + " ".join(f"{k:>9s}" for k in kinds))
    for name, counts in table.items():
        print(f"{name:48s} " + " ".join(f"{counts.get(k, 0):9d}" for k in kinds))
    total = {k: sum(c.get(k, 0) for c in table.values()) for k in kinds}
    print(f"{'total':48s} " + " ".join(f"{total[k]:9d}" for k in kinds))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
