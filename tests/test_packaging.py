"""What users install: the wheel holds every module and every file the package reads (experts, cards, tables)."""

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: the package's files that are not Python: what the package reads at run time
DATA = ("*.pt", "*.json", "*.csv")


def test_the_wheel_holds_the_whole_package(tmp_path):
    """Built from a copy of the sources (setuptools reuses an old ``build/`` folder in the checkout)."""
    src = tmp_path / "src"
    shutil.copytree(ROOT / "trex_core", src / "trex_core", ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
            str(src),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("trex_core-*.whl")
    inside = {n for n in zipfile.ZipFile(wheel).namelist() if n.startswith("trex_core/")}
    package = ROOT / "trex_core"
    source = {str(p.relative_to(ROOT)) for p in package.rglob("*.py") if "__pycache__" not in p.parts}
    source |= {str(p.relative_to(ROOT)) for pattern in DATA for p in package.rglob(pattern)}
    assert source - inside == set(), f"files of the source tree missing from the wheel: {sorted(source - inside)}"
    assert {"trex_core/behaviour/ppo.py", "trex_core/experts/halfcheetah.pt"} <= inside


def test_the_method_does_not_know_the_book():
    """trex_core imports neither the book's machinery nor its tools, and never looks for the checkout."""
    imports = re.compile(r"^\s*(?:from|import)\s+(trexbook|papermill|nbformat|jupyter_book)\b", re.M)
    offenders = {
        (str(p.relative_to(ROOT)), m.group(1) if m else "parents[1]")
        for p in (ROOT / "trex_core").rglob("*.py")
        if (m := imports.search(p.read_text())) or "parents[1]" in p.read_text()
    }
    assert not offenders, f"the method reaches into the book: {sorted(offenders)}"
