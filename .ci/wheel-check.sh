#!/usr/bin/env bash
# The package as users get it: build the sdist, build the wheel from it, install the wheel
# into a fresh venv (the wheel alone, the locked dependencies taken from .venv) and run commands from it
# outside the source tree, so that a file missing from the package data fails here.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail() { echo ".ci/wheel-check.sh: $1" >&2; exit 1; }

.venv/bin/python -m build --outdir "$work/dist" . >"$work/build.log" 2>&1 ||
    { tail -n 30 "$work/build.log" >&2; fail "python -m build failed"; }
version=$(.venv/bin/python -c 'import gfopt; print(gfopt.__version__)')
ls "$work/dist/gfopt-$version.tar.gz" "$work/dist/gfopt-$version-py3-none-any.whl" >/dev/null ||
    fail "expected gfopt-$version sdist and wheel, got: $(ls "$work/dist")"
grep -q "^version: $version\$" CITATION.cff || fail "CITATION.cff does not say version: $version"

python3 -m venv "$work/venv"
# The dependencies are the locked set already installed in .venv (installing them again takes
# 8 minutes here): a plain path line puts .venv's site-packages after the fresh venv's own,
# without running its .pth files, so .venv's editable gfopt stays invisible and only the wheel
# can be imported (checked below).
deps=$(.venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
fresh=$("$work/venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
echo "$deps" >"$fresh/locked-deps.pth"
"$work/venv/bin/pip" install -q --no-deps "$work/dist/gfopt-$version-py3-none-any.whl"
cd "$work"  # away from the source tree: only the installed wheel can be imported
gfopt="$work/venv/bin/gfopt"
where=$("$work/venv/bin/python" -c 'import gfopt; print(gfopt.__file__)')
case "$where" in "$work/venv/"*) ;; *) fail "gfopt imported from $where, not the wheel";; esac
run() { echo "+ gfopt $*"; "$gfopt" "$@" >"$work/out.txt" 2>&1 || { cat "$work/out.txt" >&2; fail "gfopt $* failed"; }; }
run --help
run show hm2017-proposed
grep -q "hm2017-proposed" "$work/out.txt" || fail "gfopt show printed no layout"
run export hm2017-proposed --edge 0.05 -o x.h
grep -q "#define" x.h || fail "the exported header has no #define"
run firmware hm2017-proposed --edge 0.05 --target host -o fw
ls fw/* >/dev/null || fail "gfopt firmware --target host wrote nothing"
run plot hm2017-proposed -o x.html
grep -q "Plotly.newPlot" x.html || fail "gfopt plot -o x.html wrote no plotly page"
echo ".ci/wheel-check.sh: gfopt $version sdist and wheel built, installed and run from $work/venv"
cd "$root"
