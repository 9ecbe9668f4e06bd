#!/usr/bin/env bash
# flexgrasp developer entry point (used by the Makefile and .ci/run).
#
#   scripts/dev.sh setup   install whatever is missing (idempotent; a second run installs nothing)
#   scripts/dev.sh serve   setup, then build the page and serve it on http://127.0.0.1:8080
#   scripts/dev.sh test    setup, then run every test, stopping at the first failure
#   scripts/dev.sh build   setup, then build the static page into dist/
#   scripts/dev.sh bench-ik  the IK benchmark natively and in headless Chromium (same code and
#                          protocol, the page's wasm profile), with the browser/native ratio
#   scripts/dev.sh bench-plan  the same for planning (RRT-Connect on the 50 wall queries)
#   scripts/dev.sh bench-task  the same for the page's pick-and-place plans (three scenes)
#
# Runs as root on Debian 12 (or with sudo). Reaches only crates.io, Debian, npm and PyPI: nothing
# here downloads from GitHub (wasm-pack runs in no-install mode, Trunk with --offline, and
# Playwright uses Debian's Chromium).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

CARGO_BIN="${CARGO_HOME:-$HOME/.cargo}/bin"
export PATH="$CARGO_BIN:$PATH"
export DEBIAN_FRONTEND=noninteractive
export TRUNK_SKIP_VERSION_CHECK=true
# Headless Chromium and native wgpu look for a Wayland/XDG runtime directory; without one libwayland
# prints a harmless but noisy warning.
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
# Chromium flags for the wasm-bindgen-test browser tests (wasm-pack test).
export WASM_BINDGEN_TEST_WEBDRIVER_JSON="$ROOT/scripts/webdriver.json"
# wasm-pack test waits this long (s) for the browser tests; the default 20 s is short on CI.
export WASM_BINDGEN_TEST_TIMEOUT="${WASM_BINDGEN_TEST_TIMEOUT:-120}"

# Versions (the wasm-bindgen CLI must equal the wasm-bindgen crate in Cargo.lock).
WASM_PACK_VERSION=0.15.1
TRUNK_VERSION=0.21.14
WASM_TARGET=wasm32-unknown-unknown
APT_PACKAGES=(chromium chromium-driver mesa-vulkan-drivers libvulkan1)
E2E_DIR="$ROOT/tests/e2e"

if [ -t 2 ]; then
  log() { printf '\033[1m==> %s\033[0m\n' "$*" >&2; }
else
  log() { printf '==> %s\n' "$*" >&2; }
fi
die() { printf 'error: %s\n' "$*" >&2; exit 1; }

as_root() {
  if [ "$(id -u)" -eq 0 ]; then
    "$@"
  elif command -v sudo >/dev/null 2>&1; then
    sudo -E "$@"
  else
    die "need root (or sudo) for: $*"
  fi
}

# --- setup ---------------------------------------------------------------------------------------

# The version of the wasm-bindgen crate in Cargo.lock (creates the lock file when missing).
lock_wasm_bindgen_version() {
  [ -f Cargo.lock ] || cargo generate-lockfile >&2
  awk '
    /^\[\[package\]\]/ { name = "" }
    /^name = /         { name = $3 }
    /^version = / && name == "\"wasm-bindgen\"" { gsub(/"/, "", $3); print $3; exit }
  ' Cargo.lock
}

# Prints the version a command reports as "<name> <version>", or nothing if it is absent.
tool_version() {
  command -v "$1" >/dev/null 2>&1 || return 0
  "$1" --version 2>/dev/null | awk 'NR == 1 { print $2 }'
}

setup_apt() {
  local missing=()
  for pkg in "${APT_PACKAGES[@]}"; do
    dpkg -s "$pkg" 2>/dev/null | grep -q '^Status: install ok installed' || missing+=("$pkg")
  done
  if [ "${#missing[@]}" -eq 0 ]; then
    log "apt: ${APT_PACKAGES[*]} already installed"
    return
  fi
  log "apt: installing ${missing[*]}"
  as_root apt-get update -q
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q "${missing[@]}"
}

setup_rust() {
  command -v cargo >/dev/null 2>&1 || die "cargo not found: install Rust with rustup first"
  if rustup target list --installed | grep -qx "$WASM_TARGET"; then
    log "rustup: $WASM_TARGET already installed"
  else
    log "rustup: adding $WASM_TARGET"
    rustup target add "$WASM_TARGET"
  fi
  for component in rustfmt clippy; do
    if ! rustup component list --installed 2>/dev/null | grep -q "^$component"; then
      log "rustup: adding $component"
      rustup component add "$component"
    fi
  done
}

setup_cargo_tools() {
  local want have
  want="$(lock_wasm_bindgen_version)"
  [ -n "$want" ] || die "no wasm-bindgen package in Cargo.lock"
  have="$(tool_version wasm-bindgen)"
  if [ "$have" = "$want" ]; then
    log "wasm-bindgen-cli $want already installed"
  else
    log "wasm-bindgen-cli: installing $want (found: ${have:-none}; ~200 s)"
    # Not --locked: its lock file wants a webpki-roots version this registry lacks.
    cargo install wasm-bindgen-cli --version "$want" --force
  fi

  have="$(tool_version wasm-pack)"
  if [ "$have" = "$WASM_PACK_VERSION" ]; then
    log "wasm-pack $WASM_PACK_VERSION already installed"
  else
    log "wasm-pack: installing $WASM_PACK_VERSION (found: ${have:-none}; ~150 s)"
    cargo install wasm-pack --version "$WASM_PACK_VERSION" --locked --force
  fi

  have="$(tool_version trunk)"
  if [ "$have" = "$TRUNK_VERSION" ]; then
    log "trunk $TRUNK_VERSION already installed"
  else
    log "trunk: installing $TRUNK_VERSION (found: ${have:-none}; ~560 s)"
    cargo install trunk --version "$TRUNK_VERSION" --locked --force
  fi
}

setup_npm() {
  command -v node >/dev/null 2>&1 || die "node not found (Node.js >= 20 is needed for tests/e2e)"
  command -v npm >/dev/null 2>&1 || die "npm not found"
  local stamp="$E2E_DIR/node_modules/.flexgrasp-lock.sha256" want
  want="$(sha256sum "$E2E_DIR/package-lock.json" | cut -d' ' -f1)"
  if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] &&
    [ -d "$E2E_DIR/node_modules/playwright-core" ]; then
    log "npm: tests/e2e dependencies up to date"
    return
  fi
  log "npm: npm ci in tests/e2e"
  (cd "$E2E_DIR" && npm ci --no-audit --no-fund --loglevel=error)
  echo "$want" >"$stamp"
}

setup() {
  local start=$SECONDS
  setup_apt
  setup_rust
  setup_cargo_tools
  setup_npm
  log "setup done in $((SECONDS - start)) s"
}

# --- build / serve -------------------------------------------------------------------------------

build_page() {
  # Fetch crates first so that Trunk's --offline cargo build finds them.
  cargo fetch --quiet
  trunk build --release --offline
}

serve() {
  setup
  cargo fetch --quiet
  log "serving the page on http://127.0.0.1:8080 (Ctrl-C stops)"
  exec trunk serve --release --offline
}

# --- test ----------------------------------------------------------------------------------------

STAGE_NAMES=()
STAGE_TIMES=()

stage() {
  local name="$1" start=$SECONDS status=0
  shift
  log "$name: $*"
  # A subshell with errexit on, outside any `||` (where bash would ignore `set -e` in functions).
  set +e
  (
    set -e
    "$@"
  )
  status=$?
  set -e
  STAGE_NAMES+=("$name")
  STAGE_TIMES+=("$((SECONDS - start))")
  if [ "$status" -ne 0 ]; then
    log "FAILED: $name (exit $status after $((SECONDS - start)) s)"
    print_times
    exit "$status"
  fi
  log "ok: $name ($((SECONDS - start)) s)"
}

print_times() {
  local i
  printf '\nstage timings:\n' >&2
  for i in "${!STAGE_NAMES[@]}"; do
    printf '  %5s s  %s\n' "${STAGE_TIMES[$i]}" "${STAGE_NAMES[$i]}" >&2
  done
}

wasm_pack_test() {
  # --mode no-install: use the wasm-bindgen on PATH, never download (a download would fail here).
  wasm-pack test --headless --chrome --mode no-install "$1"
}

e2e() {
  # perf.test.mjs compares the page's plans with the release CLI's for the same request.
  cargo build --release -p flexgrasp-cli
  (cd "$E2E_DIR" && node --test --test-concurrency=1 ./*.test.mjs)
}

run_tests() {
  stage "setup" setup
  stage "rustfmt" cargo fmt --all --check
  stage "clippy (native)" cargo clippy --workspace --all-targets -- -D warnings
  stage "clippy (wasm32)" cargo clippy --target "$WASM_TARGET" \
    -p flexgrasp-core -p flexgrasp-web -p flexgrasp-render --all-targets -- -D warnings
  stage "cargo test" cargo test --workspace
  stage "core tests in Chromium" wasm_pack_test crates/flexgrasp-core
  stage "web tests in Chromium" wasm_pack_test crates/flexgrasp-web
  stage "trunk build" build_page
  stage "end-to-end tests (Playwright)" e2e
  print_times
  log "all tests passed"
}

# --- benchmarks ----------------------------------------------------------------------------------

# tests/browser_ik_bench.rs: its native twin (release, pinned to one core when taskset exists), then
# the browser run built with the page's profile (wasm-release), given the native median and mean so
# that it prints the ratios. Numbers are noisy while other builds run on the machine.
# A browser benchmark test with a native twin (tests/browser_<what>_bench.rs): the native run
# (release, pinned to one core when taskset exists), then the browser run built with the page's
# profile (wasm-release), given the native median and mean so that it prints the ratios.
# $1: ik, plan or task; $2: the unit of the JSON fields (us or ms). Numbers are noisy while other builds
# run on the machine.
bench_twin() {
  local what="$1" unit="$2" native browser median mean pin=() env_name
  command -v taskset >/dev/null 2>&1 && pin=(taskset -c 0)
  env_name="FLEXGRASP_NATIVE_$(tr '[:lower:]' '[:upper:]' <<<"$what")_BENCH"
  log "load average $(cut -d' ' -f1-3 /proc/loadavg) (other work on the machine skews the numbers)"
  native="$("${pin[@]}" cargo test --release -q -p flexgrasp-core --test "browser_${what}_bench" -- \
    --ignored --nocapture | grep -o "bench ${what} (native): .*")" || die "native ${what} bench failed"
  echo "$native"
  median="$(sed -n "s/.*\"time_${unit}_median\":\([0-9.]*\).*/\1/p" <<<"$native")"
  mean="$(sed -n "s/.*\"time_${unit}_mean\":\([0-9.]*\).*/\1/p" <<<"$native")"
  browser="$(env "$env_name=$median,$mean" \
    CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUNNER=wasm-bindgen-test-runner \
    cargo test --target "$WASM_TARGET" --profile wasm-release -p flexgrasp-core \
    --test "browser_${what}_bench" -- --nocapture | grep -o "bench ${what} (browser): .*")" ||
    die "browser ${what} bench failed"
  echo "$browser"
}

case "${1:-}" in
  setup) setup ;;
  serve) serve ;;
  build) setup && build_page ;;
  test) run_tests ;;
  e2e) e2e ;;
  bench-ik) setup && bench_twin ik us ;;
  bench-plan) setup && bench_twin plan ms ;;
  bench-task) setup && bench_twin task ms ;;
  *)
    echo "usage: $0 {setup|serve|test|build|e2e|bench-ik|bench-plan|bench-task}" >&2
    exit 2
    ;;
esac
