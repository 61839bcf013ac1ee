#!/usr/bin/env bash
# Make sure a shared libLLVM >= 16 exists for Mitsuba's llvm_ad_rgb (libLLVM 15 crashes in JIT code).
set -euo pipefail

have_llvm() {
  shopt -s nullglob
  local found=(/usr/lib/*/libLLVM-1[6-9]*.so* /usr/lib/*/libLLVM-[2-9][0-9]*.so*
               /usr/lib/*/libLLVM.so.1[6-9]* /usr/lib/llvm-1[6-9]/lib/libLLVM*.so*)
  [ ${#found[@]} -gt 0 ]
}

if [ -n "${DRJIT_LIBLLVM_PATH:-}" ] && [ -f "$DRJIT_LIBLLVM_PATH" ]; then exit 0; fi
if have_llvm; then exit 0; fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  echo "installing libllvm19 (Mitsuba's LLVM backend needs libLLVM >= 16)"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libllvm19 >/dev/null
  have_llvm && exit 0
fi
echo "dsgen needs a shared libLLVM >= 16 for Mitsuba's llvm_ad_rgb variant." >&2
echo "  Debian/Ubuntu: sudo apt-get install -y libllvm19" >&2
echo "  elsewhere: install LLVM >= 16 and set DRJIT_LIBLLVM_PATH=/path/to/libLLVM.so" >&2
exit 1
