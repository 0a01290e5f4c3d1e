"""The package imports from any folder: the repo root (where the source ``wamhand_warp/`` shadows an
installed copy), and elsewhere (the installed package, editable or not), with kernels/ and cli/ as
``wamhand_warp.kernels`` / ``.cli`` and never as bare top-level modules."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

_PROBE = r"""
import json, sys
import wamhand_warp, wamhand_warp.kernels, wamhand_warp.cli
import wamhand_warp.tasks.case_study.study
print(json.dumps({
    "package": wamhand_warp.__file__,
    "kernels": wamhand_warp.kernels.__file__,
    "cli": wamhand_warp.cli.__file__,
    "bare": sorted(m for m in sys.modules if m.split(".")[0] in ("kernels", "cli", "assets")),
}))
"""


def _env(pythonpath: str | None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    return env


def _run(args, cwd, pythonpath=None):
    return subprocess.run([sys.executable, *args], cwd=cwd, env=_env(pythonpath), capture_output=True, text=True,
                          timeout=120)  # fmt: skip


def _installed() -> bool:
    res = _run(["-c", "import wamhand_warp"], cwd="/")
    return res.returncode == 0


def test_version_from_the_repo_root():
    """``python -m wamhand_warp --version`` in the clone (no PYTHONPATH): the source tree's package."""
    res = _run(["-m", "wamhand_warp", "--version"], cwd=REPO)
    assert res.returncode == 0, res.stderr[-2000:]
    from wamhand_warp import __version__

    assert __version__ in res.stdout


def test_imports_from_the_repo_root_resolve_to_the_tree():
    """From the repo root the case-study module imports, kernels/ and cli/ come from this tree (not
    from an installed copy), and no bare ``kernels`` / ``cli`` / ``assets`` module is loaded."""
    res = _run(["-c", _PROBE], cwd=REPO)
    assert res.returncode == 0, res.stderr[-2000:]
    got = json.loads(res.stdout.strip().splitlines()[-1])
    assert Path(got["package"]).resolve() == REPO / "wamhand_warp" / "__init__.py"
    assert Path(got["kernels"]).resolve() == REPO / "kernels" / "__init__.py"
    assert Path(got["cli"]).resolve() == REPO / "cli" / "__init__.py"
    assert got["bare"] == []


def test_imports_from_elsewhere_use_one_installed_tree(tmp_path):
    """From an unrelated folder (no PYTHONPATH) the installed package — editable (kernels/ beside
    wamhand_warp/) or not (kernels/ inside it) — gives kernels and cli of the same installation."""
    if not _installed():
        pytest.skip("wamhand-warp is not installed in this interpreter (only PYTHONPATH)")
    res = _run(["-c", _PROBE], cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    got = json.loads(res.stdout.strip().splitlines()[-1])
    pkg = Path(got["package"]).resolve().parent
    for name in ("kernels", "cli"):
        where = Path(got[name]).resolve().parent.parent
        assert where in (pkg, pkg.parent), (name, got)
    assert got["bare"] == []


def test_every_package_of_the_tree_is_installed():
    """List every package folder of the tree in pyproject.toml's [tool.setuptools] packages: a folder left
    out installs without its modules, and a non-editable install cannot import it."""
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    listed = set(tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    mapping = {"wamhand_warp": root / "wamhand_warp", "wamhand_warp.kernels": root / "kernels",
               "wamhand_warp.cli": root / "cli", "wamhand_warp.assets": root / "assets"}  # fmt: skip
    found = set()
    for name, folder in mapping.items():
        for init in folder.rglob("__init__.py"):
            rel = init.parent.relative_to(folder)
            found.add(".".join([name, *rel.parts]) if rel.parts else name)
    assert sorted(found - listed) == [], "package folders missing from pyproject.toml's packages"
