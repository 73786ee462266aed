import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
ALGORITHM_PAGES = [
    "rlad_sac",
    "rlad_td3",
    "rlad_tqc",
    "rlad_crossq",
    "rlad_cql",
    "rlad_bear",
    "offline",
    "td3_bc",
    "bc",
    "iql",
    "cql",
    "bear",
]


def test_docs_build_without_warnings(tmp_path: Path) -> None:
    pytest.importorskip("sphinx")
    output = tmp_path / "html"
    command = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html"]
    command += ["-d", str(tmp_path / "doctrees"), str(ROOT / "docs"), str(output)]
    environment = {**os.environ, "OMP_NUM_THREADS": "1"}
    result = subprocess.run(command, cwd=ROOT, env=environment, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, f"The documentation build failed:\n{result.stdout}\n{result.stderr}"
    assert (output / "index.html").is_file()
    missing = [page for page in ALGORITHM_PAGES if not (output / "modules" / f"{page}.html").is_file()]
    assert not missing, f"Algorithm pages missing from the build: {missing}"
    # Self-contained: no page loads a remote script, stylesheet or image
    for page in output.rglob("*.html"):
        text = page.read_text(encoding="utf-8")
        assert 'src="http' not in text and '<link rel="stylesheet" href="http' not in text, page
