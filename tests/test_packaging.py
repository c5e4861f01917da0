"""What users install: the wheel holds every module and every file the package reads (experts, cards, tables)."""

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
