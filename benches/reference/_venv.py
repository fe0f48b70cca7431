"""Re-runs the calling script under the reference venv (setup.sh), so that every script in
benches/reference/ installs its own pinned Python packages: `python3 SCRIPT …` works on a
bare Python 3 with pip."""
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))


def ensure():
    venv = os.path.abspath(os.environ.get("RA6D_REF_VENV", "/tmp/ra6d-ref-venv"))
    if os.path.abspath(sys.prefix) == venv and os.environ.get("RA6D_REF_READY") == "1":
        return
    py = subprocess.run(["bash", os.path.join(HERE, "setup.sh")], check=True,
                        stdout=subprocess.PIPE, text=True).stdout.strip().splitlines()[-1]
    os.environ["RA6D_REF_READY"] = "1"
    os.execv(py, [py, os.path.abspath(sys.argv[0])] + sys.argv[1:])
