#!/usr/bin/env bash
# The reference side's own Python environment (docs/benchmarks.md, "Side by side with the
# references"): a venv at $RA6D_REF_VENV (default /tmp/ra6d-ref-venv) with pinned numpy,
# scipy, Pillow and Open3D (CPU build) from PyPI. Idempotent: does nothing when the venv
# already has these versions. Nothing of the Rust project downloads anything.
#
#   bash benches/reference/setup.sh        # prints the venv's python on stdout
set -euo pipefail
venv=${RA6D_REF_VENV:-/tmp/ra6d-ref-venv}
pins=(numpy==2.4.6 scipy==1.17.1 pillow==13.0.0 open3d-cpu==0.20.0)
py="$venv/bin/python"
check='import numpy, scipy, PIL, open3d
assert (numpy.__version__, scipy.__version__, PIL.__version__, open3d.__version__) == ("2.4.6", "1.17.1", "13.0.0", "0.20.0")'
if [ -x "$py" ] && "$py" -c "$check" 2>/dev/null; then
  echo "$py"; exit 0
fi
# Open3D's wheel links libusb-1.0 (Debian: libusb-1.0-0)
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "setup.sh: installing libusb-1.0-0 (Open3D needs it)" >&2
    apt-get install -y libusb-1.0-0 >&2 || { apt-get update >&2 && apt-get install -y libusb-1.0-0 >&2; }
  else
    echo "setup.sh: Open3D needs libusb-1.0.so.0 (Debian/Ubuntu: apt-get install libusb-1.0-0)" >&2
  fi
fi
echo "setup.sh: creating $venv with ${pins[*]}" >&2
python3 -m venv "$venv" >&2
"$py" -m pip install --quiet "${pins[@]}" >&2
"$py" -c "$check" >&2
echo "$py"
