#!/usr/bin/env bash
# Builds the Cortex-M7 binary, runs it under QEMU (mps2-an500, semihosting, -icount shift=0) and
# prints its flash and RAM use. Exits non-zero if the f32 torques miss the host's f64 values, the
# instruction-count calibration fails, or QEMU is missing and cannot be installed.
set -euo pipefail
cd "$(dirname "$0")"

if ! command -v qemu-system-arm >/dev/null; then
    sudo_cmd=""; [ "$(id -u)" -ne 0 ] && sudo_cmd="sudo"
    $sudo_cmd apt-get install -y -q qemu-system-arm >/dev/null
fi
rustup target add thumbv7em-none-eabihf >/dev/null 2>&1 || true
rustup component add llvm-tools >/dev/null 2>&1 || true

cargo fmt --check
cargo clippy -q --release -- -D warnings
cargo build --release -q
dir=target/thumbv7em-none-eabihf/release
run() {
    timeout 300 qemu-system-arm -cpu cortex-m7 -machine mps2-an500 -nographic \
        -semihosting-config enable=on,target=native -icount shift=0 -kernel "$1"
}
size="$(find "$(rustc --print sysroot)" -name llvm-size -type f | head -1)"
report() {
    [ -n "$size" ] || return 0
    "$size" -A "$1" | awk -v name="$2" '
        $1 == ".vector_table" || $1 == ".text" || $1 == ".rodata" { flash += $2 }
        $1 == ".data" { flash += $2; ram += $2 }
        $1 == ".bss" || $1 == ".uninit" { ram += $2 }
        END { printf "%s: flash %d bytes (%.1f KiB), static RAM %d bytes (plus the stack high-water mark above)\n", name, flash, flash / 1024, ram }'
}
run "$dir/armbus-qemu"
report "$dir/armbus-qemu" "checks binary (with its test vectors and replay data)"
run "$dir/footprint"
report "$dir/footprint" "controller footprint (bus master, Gauss law, 7 joints, f32)"
run "$dir/footprint_damiao"
report "$dir/footprint_damiao" "Damiao master footprint (Gauss law, 7 motors, f32, with its motors' answers)"
run "$dir/footprint_cia402"
report "$dir/footprint_cia402" "CiA 402 master footprint (Gauss law, 7 drives, f32, both paths, with its drives' answers)"
