"""The project as a user installs it: a wheel, not the source tree, flies JSBSim."""

import json
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def packages_in_tree() -> set[str]:
    """Every folder with an __init__.py under the two top-level packages, plus the airframes."""
    found = {"harness.aircraft"}
    for top in ("controllers", "harness"):
        found |= {".".join(init.parent.relative_to(ROOT).parts) for init in (ROOT / top).rglob("__init__.py")}
    return found


@pytest.mark.unit
def test_the_package_list_names_every_package_in_the_tree():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    assert listed == packages_in_tree()


def run(*args, **kw):
    return subprocess.run(args, capture_output=True, text=True, check=False, timeout=900, **kw)


@pytest.mark.cli
def test_a_wheel_installed_in_a_fresh_venv_flies_jsbsim(tmp_path):
    """Build the wheel, install it alone into a new venv and fly the paper briefly, from a
    folder outside the source tree. The venv finds the dependencies in this environment's
    site-packages through a plain path file (no network needed); a path file does not run the
    .pth files there, so this project's own editable install stays out of it."""
    built = run(
        sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path / "dist"), str(ROOT)
    )
    assert built.returncode == 0, built.stderr[-2000:]
    (wheel,) = (tmp_path / "dist").glob("*.whl")
    venv = tmp_path / "venv"
    made = run(sys.executable, "-m", "venv", str(venv))
    assert made.returncode == 0, made.stderr
    python = venv / "bin" / "python"
    site_dir = run(
        str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"
    ).stdout.strip()
    ours = dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))
    (Path(site_dir) / "dependencies.pth").write_text("".join(f"{path}\n" for path in ours))
    installed = run(str(python), "-m", "pip", "install", "--no-deps", "-q", str(wheel))
    assert installed.returncode == 0, installed.stderr[-2000:]

    work = tmp_path / "elsewhere"
    work.mkdir()
    where = run(str(python), "-c", "import harness; print(harness.__file__)", cwd=work)
    assert where.stdout.strip().startswith(str(venv)), f"harness imported from {where.stdout}"
    out = work / "run"
    flown = run(
        str(venv / "bin" / "harness"),
        *("run", "paper", "--plant", "jsbsim", "--no-figures", "--set", "duration_s=2", "--out", str(out)),
        cwd=work,
    )
    # exit 1: two seconds cannot reach the destination; 2 or 3 would be a missing airframe
    assert flown.returncode == 1, flown.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["plant"] == "jsbsim" and summary["outcome"] == "timeout"
    assert summary["sim_time_s"] >= 1.9
