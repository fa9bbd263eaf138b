"""A script in the folder that holds a clone named jaxpen, with the README's
editable install: `import jaxpen` gives the package, not the clone's folder as an
empty namespace package (which Python finds first on the script's path)."""

import os
import site
import subprocess
import sys
import sysconfig
from pathlib import Path
from shutil import copytree, ignore_patterns

import pytest
from conftest import Job, job_dir

REPO = Path(__file__).resolve().parent.parent
OFFLINE = ["--no-index", "--no-deps", "--no-build-isolation", "--disable-pip-version-check", "-q"]
SCRIPT = "import jaxpen; print(jaxpen.__file__, hasattr(jaxpen, 'fit'))\n"


def _run(cmd, cwd):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True)


def _situation(tmp):
    """holder/jaxpen: a copy of the repository, installed editable (pip install -e,
    the README's install) in a fresh venv whose dependencies are this one's; the
    script holder/script.py run with and without the clone's root __init__.py."""
    holder = Path(tmp) / "holder"
    clone = copytree(REPO, holder / "jaxpen", symlinks=True, ignore=ignore_patterns(
        ".git", ".venv", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache", "tests", "benchmarks",
        "docs", "fits"))
    venv = Path(tmp) / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", venv], check=True)
    python = venv / "bin" / "python"
    purelib = sysconfig.get_path("purelib", vars={"base": str(venv), "platbase": str(venv)})
    Path(purelib, "dependencies.pth").write_text("".join(p + "\n" for p in site.getsitepackages()))
    p = _run([sys.executable, "-m", "pip", "--python", python, "install", *OFFLINE, "-e", clone], holder)
    assert p.returncode == 0, p.stderr
    (holder / "script.py").write_text(SCRIPT)
    fixed = _run([python, "script.py"], holder)
    (clone / "__init__.py").unlink()
    trap = _run([python, "script.py"], holder)
    return clone, fixed, trap


_SITUATION = Job(lambda: _situation(job_dir("clone-folder")))


@pytest.mark.slow
def test_a_script_beside_the_clone_imports_the_package():
    clone, fixed, trap = _SITUATION.result()
    assert fixed.returncode == 0, fixed.stderr
    module, has_fit = fixed.stdout.split()
    assert Path(module) == clone / "jaxpen" / "__init__.py" and has_fit == "True"
    # without the clone's root __init__.py: the empty namespace package of the issue
    if trap.returncode == 0 and trap.stdout.split()[-1] == "True":
        pytest.fail(f"the trap did not reproduce, so this test cannot see the fix: {trap.stdout}")
    assert trap.stdout.split() == ["None", "False"], trap.stdout + trap.stderr
