#!/usr/bin/env bash
# Builds the two bare-metal images of the frame loop and runs them under QEMU with
# semihosting; saves their output to target/firmware/{cortex-m4,aarch64}.log, which
# tests/tests/firmware_golden.rs compares with the host build's hashes.
# Installs Debian's second Rust toolchain (rustc-web: rustc 1.96 with the standard library
# sources, for -Zbuild-std=core), lld and QEMU when they are missing (needs root or sudo).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=target/firmware
mkdir -p "$OUT"

need=()
[ -x /usr/bin/rustc ] && [ -d /usr/lib/rustlib/src/rust/library/core ] || need+=(rustc-web cargo-web rust-web-src)
command -v ld.lld >/dev/null || need+=(lld)
command -v qemu-system-arm >/dev/null && command -v qemu-system-aarch64 >/dev/null || need+=(qemu-system-arm)
command -v arm-none-eabi-size >/dev/null || need+=(binutils-arm-none-eabi)
command -v aarch64-linux-gnu-size >/dev/null || need+=(binutils-aarch64-linux-gnu)
if [ ${#need[@]} -gt 0 ]; then
  echo "firmware.sh: installing ${need[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need[@]}"
fi

build() { # dir
  (cd "firmware-sim/$1" && RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 /usr/bin/cargo build --release --locked -q)
}

echo "firmware.sh: building cortex-m4 and aarch64 images"
build cortex-m4
build aarch64
M4=firmware-sim/cortex-m4/target/thumbv7em-none-eabihf/release/tod-fw-cortex-m4
A64=firmware-sim/aarch64/target/aarch64-unknown-none/release/tod-fw-aarch64
arm-none-eabi-size "$M4" | tee "$OUT/cortex-m4.size"
aarch64-linux-gnu-size "$A64" | tee "$OUT/aarch64.size"

run() { # name timeout qemu args...
  local name=$1 t=$2; shift 2
  local start=$SECONDS
  if ! timeout "$t" "$@" >"$OUT/$name.log.tmp" 2>&1; then
    cat "$OUT/$name.log.tmp"; echo "firmware.sh: $name run failed or timed out (${t}s)"; exit 1
  fi
  mv "$OUT/$name.log.tmp" "$OUT/$name.log"
  echo "firmware.sh: $name ran in $((SECONDS - start)) s: $(grep -c '^hash ' "$OUT/$name.log") hashes -> $OUT/$name.log"
}
run cortex-m4 120 qemu-system-arm -M mps2-an386 -cpu cortex-m4 \
  -semihosting-config enable=on,target=native -nographic -monitor none -serial none -kernel "$M4"
run aarch64 300 qemu-system-aarch64 -M virt -cpu cortex-a72 -m 1G -nic none \
  -semihosting-config enable=on,target=native -nographic -monitor none -serial none -kernel "$A64"
