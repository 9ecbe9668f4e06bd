# flexgrasp: `make serve` builds and serves the page, `make test` runs every test.
# Both install whatever is missing first (scripts/dev.sh setup) and are safe to repeat.

.PHONY: serve test setup build clean-page

## Build the page and serve it on http://127.0.0.1:8080.
serve:
	bash scripts/dev.sh serve

## Run every test (formatting, clippy, native tests, browser tests, page build, end-to-end).
test:
	bash scripts/dev.sh test

## Only install the tools (Rust target, wasm-bindgen-cli, wasm-pack, Trunk, Chromium, npm deps).
setup:
	bash scripts/dev.sh setup

## Build the static page into dist/.
build:
	bash scripts/dev.sh build

clean-page:
	rm -rf dist tests/e2e/artifacts
