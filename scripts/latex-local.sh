#!/usr/bin/env bash
# pdflatex with booktabs / amssymb / graphicx / longtable, from Debian's packages (texlive-latex-recommended,
# ~50 s): the test suite compiles `gstereo report --format latex` with it (CI calls this from .ci/run).
set -euo pipefail
if command -v pdflatex >/dev/null && kpsewhich booktabs.sty >/dev/null; then
    exit 0
fi
apt-get update -qq || apt-get update -qq
apt-get install -y -qq --no-install-recommends texlive-latex-recommended >/dev/null
echo "latex-local: $(pdflatex --version | head -1)" >&2
