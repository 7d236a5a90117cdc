#!/bin/sh
# Build stmr-agent for a robot's Raspberry Pi (Ubuntu 22.04 / 24.04 arm64) on an x86-64 Debian or
# Ubuntu machine, then bundle it: ./deploy/cross/build-aarch64.sh [FLEET.toml [OUT]]
#
# Needs: the Rust target (installed here with rustup), Debian/Ubuntu's cross gcc as the linker
# (.cargo/config.toml names it; `sudo apt install gcc-aarch64-linux-gnu`), and for trying the
# binary here, qemu-user (`sudo apt install qemu-user-static`).
set -eu
cd "$(dirname "$0")/../.."
target=aarch64-unknown-linux-gnu
if ! command -v aarch64-linux-gnu-gcc >/dev/null 2>&1; then
    echo "aarch64-linux-gnu-gcc is missing: sudo apt install gcc-aarch64-linux-gnu" >&2
    exit 1
fi
rustup target list --installed | grep -qx "$target" || rustup target add "$target"
cargo build --release --locked --target "$target" -p stmr-agent --bin stmr-agent
built="target/$target/release/stmr-agent"
# The release profile keeps debug info (for profiling here); the robot needs none of it.
bin="target/$target/release/stmr-agent-robot"
aarch64-linux-gnu-strip -o "$bin" "$built"
echo "built $built ($(du -h "$built" | cut -f1)), stripped for the robot: $bin ($(du -h "$bin" | cut -f1))"
echo "it needs: $(aarch64-linux-gnu-readelf -d "$bin" | sed -n 's/.*NEEDED.*\[\(.*\)\]/\1/p' | tr '\n' ' ')"
echo "newest glibc symbol version it uses: $(aarch64-linux-gnu-objdump -T "$bin" | grep -o 'GLIBC_[0-9.]*' | sort -uV | tail -1) (Ubuntu 22.04 has 2.35, 24.04 has 2.39)"
if command -v qemu-aarch64-static >/dev/null 2>&1; then
    # ZENOH_RUNTIME set: the agent does not re-execute itself to set it, which qemu-user without binfmt cannot follow.
    ZENOH_RUNTIME=x qemu-aarch64-static -L /usr/aarch64-linux-gnu "$bin" --version
fi
if [ $# -ge 1 ]; then
    cargo build --release --locked --bin stmr --bin stmr-world --bin stmr-monitor
    ./target/release/stmr deploy bundle "$1" --target "$target" --agent "$bin" --out "${2:-deploy-out/bundles}"
fi
