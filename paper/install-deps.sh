#!/usr/bin/env bash
# Debian packages that `make -C paper` needs: pdflatex, bibtex, latexmk and the LaTeX packages
# the manuscript uses (amsmath, booktabs, graphicx, natbib, microtype, hyperref, geometry).
# About 160 MB installed (about 45 MB to download) with --no-install-recommends; texlive-latex-extra
# and texlive-science are not needed. Run as root (CI does), or with sudo.
set -euo pipefail
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends \
    latexmk texlive-latex-base texlive-latex-recommended texlive-fonts-recommended
for tool in pdflatex bibtex latexmk; do
    command -v "$tool" >/dev/null || { echo "paper/install-deps.sh: $tool missing after install" >&2; exit 1; }
done
