"""Python packages for the bench scripts: import them, or re-run the script under
target/bench-venv (the repo's target dir, the one benches/batch.py uses), installing them there
with pip first, or say why that cannot be done.
"""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VENV = ROOT / "target" / "bench-venv"


def ensure(script, modules, packages):
    """Make `modules` importable for `script` (its __file__), installing `packages` if needed.

    Returns when they import here; otherwise re-executes `script` with the virtual
    environment's Python (so it never returns), or exits with the reason.
    """
    name = Path(script).name
    try:
        for m in modules:
            __import__(m)
        return
    except ImportError:
        pass
    py = VENV / "bin" / "python"
    marker = "ORIFICE_BENCH_REEXEC"
    if os.environ.get(marker) == "1":
        sys.exit("%s: %s still missing under %s; install them with '%s -m pip install %s'"
                 % (name, "/".join(modules), sys.executable, sys.executable, " ".join(packages)))
    probe = "import " + ", ".join(modules)

    def has_deps():
        return py.exists() and subprocess.run([str(py), "-c", probe],
                                              capture_output=True).returncode == 0

    if not has_deps():
        print("%s is not installed: using a virtual environment in %s" % ("/".join(packages), VENV),
              file=sys.stderr)
        try:
            if not py.exists():
                subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True,
                               capture_output=True, text=True)
            subprocess.run([str(py), "-m", "pip", "install", "--quiet", *packages],
                           check=True, capture_output=True, text=True)
        except (subprocess.CalledProcessError, OSError) as e:
            detail = (getattr(e, "stderr", "") or str(e)).strip()[-400:]
            sys.exit("%s needs %s, and could not install them into %s: %s"
                     % (name, " and ".join(packages), VENV, detail))
        if not has_deps():
            sys.exit("%s: installed %s into %s but cannot import them" % (name, " ".join(packages), VENV))
    env = dict(os.environ, **{marker: "1"})
    os.execve(str(py), [str(py), str(Path(script).resolve())] + sys.argv[1:], env)
