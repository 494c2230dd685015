#!/bin/sh
# Debian packages the firmware area needs: the Cortex-M cross compiler and its
# C library, QEMU for the emulated board, clang and its libFuzzer runtime for the
# fuzz target, gcc for the host board. Idempotent and quiet: installs only what
# is missing, then checks that every tool the tests use is really there.
#
# The libFuzzer runtime is not part of Debian's clang package (it lives in
# libclang-rt-N-dev); libclang-rt-dev is the package that tracks the default
# clang, as the clang package does, so the two always match without naming a
# version that a later Debian lacks. The check at the end links a fuzzer with
# the installed clang, so a mismatch fails here and not in the tests.
set -eu
PACKAGES="gcc libc6-dev gcc-arm-none-eabi binutils-arm-none-eabi libnewlib-arm-none-eabi
qemu-system-arm clang libclang-rt-dev"
missing=""
for pkg in $PACKAGES; do
    if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
        missing="$missing $pkg"
    fi
done
if [ -n "$missing" ]; then
    SUDO=""
    [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    export DEBIAN_FRONTEND=noninteractive
    $SUDO apt-get update -qq >/dev/null
    # shellcheck disable=SC2086
    $SUDO apt-get install -y -qq --no-install-recommends $missing >/dev/null
fi

fail() {
    echo ".ci/install-firmware-deps.sh: $1" >&2
    exit 1
}
for tool in gcc clang arm-none-eabi-gcc arm-none-eabi-objcopy arm-none-eabi-size qemu-system-arm; do
    command -v "$tool" >/dev/null 2>&1 || fail "$tool not found after installing:$PACKAGES"
done
probe=$(mktemp -d)
trap 'rm -rf "$probe"' EXIT
cat >"$probe/fuzz.c" <<'EOF'
#include <stddef.h>
#include <stdint.h>
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) { (void)data; (void)size; return 0; }
EOF
clang -fsanitize=fuzzer "$probe/fuzz.c" -o "$probe/fuzz" 2>"$probe/err" ||
    fail "clang $(clang -dumpversion) cannot link a libFuzzer target (libclang-rt-dev): $(head -n 1 "$probe/err")"
