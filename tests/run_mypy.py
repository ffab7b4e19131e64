"""Type-check armcap and its tests with ``mypy --strict`` (the settings in pyproject.toml).

Run: ``.venv/bin/python tests/run_mypy.py [MYPY ARGS ...]``; ``.ci/run`` runs it. The
repository root is the package ``armcap`` (DESIGN.md), a layout mypy cannot map by itself:
the script links the root as ``armcap`` in a temporary directory and checks ``-p armcap``
there. Exit status that of mypy (0: no errors).
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from mypy import api

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str]) -> int:
    with tempfile.TemporaryDirectory(prefix="armcap-mypy-") as tmp:
        (Path(tmp) / "armcap").symlink_to(ROOT, target_is_directory=True)
        here = Path.cwd()
        os.chdir(tmp)
        try:
            cache = [] if "--cache-dir" in argv else ["--cache-dir", str(ROOT / ".mypy_cache")]
            config = ["--config-file", str(ROOT / "pyproject.toml"), *cache]
            out, err, status = api.run([*config, "-p", "armcap", *argv])
        finally:
            os.chdir(here)
    sys.stdout.write(out)
    sys.stderr.write(err)
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
