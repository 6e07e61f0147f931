# leafcube make targets. `make demo` and `make test` work on a fresh machine (Python 3.11+, Node 20+).
# Sidecars as pattern rules: `make -j sidecars MAPS=dir OUT=dir` builds maps in parallel and
# rebuilds only those whose BSP (or leafcube itself) changed.

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
LEAFCUBE ?= $(VENV)/bin/leafcube
STAMP := $(VENV)/.installed
BUILD := build
FLAVOUR ?= auto
COMPRESS ?= none

.PHONY: all demo test test-python test-client lint sidecars bench clean help generate

all: help

help:
	@echo "make demo                     build the built-in sample map's sidecar and show it"
	@echo "make test                     install what is needed, run every test and the linters"
	@echo "make test-client              the client's node tests (TAP in build/test-client.tap), the bench's BSP peer, typecheck"
	@echo "make sidecars MAPS=dir OUT=dir  build every MAPS/*.bsp into OUT/<map>/ (make -j safe)"
	@echo "make verify                   every shared map: build, JS lookups (100k points + entities), replay"
	@echo "make test-browser             the real-browser test alone (installs Debian chromium if missing)"
	@echo "make chromium                 install Debian's chromium if /usr/bin/chromium is missing (test-browser, bench)"
	@echo "make view [MAP=x.bsp] [PORT=8000]  build a map's sidecar and world preview, serve the viewer on 127.0.0.1"
	@echo "make bench                    benchmarks against peers and the floor -> bench/results.md"
	@echo "make fuzz [FUZZ_SECONDS=60]   atheris fuzzing of the BSP reader and sidecar build"
	@echo "make generate                 rewrite the copies of the sidecar declaration (JS table, schema, README)"
	@echo "make consistency [MAPS=dir]   ambient cubes against the lightmaps, per shared map -> bench/consistency.md"
	@echo "make clean                    remove build outputs"

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test]'
	touch $@

client/node_modules/.package-lock.json: client/package.json client/package-lock.json
	cd client && npm ci --no-audit --no-fund --loglevel=error
	touch $@

# --- the README's main job ------------------------------------------------------------------------
SAMPLE_BSP := $(BUILD)/sample/leafcube_sample.bsp
SAMPLE_SIDECAR := $(BUILD)/sample/leafcube_sample

demo: $(STAMP)
	$(LEAFCUBE) sample -o $(SAMPLE_BSP)
	$(LEAFCUBE) inspect $(SAMPLE_BSP)
	$(LEAFCUBE) build $(SAMPLE_BSP) -o $(SAMPLE_SIDECAR) --flavour $(FLAVOUR) --compress $(COMPRESS)
	$(LEAFCUBE) inspect $(SAMPLE_SIDECAR)
	@ls -l $(SAMPLE_SIDECAR)

# --- tests ------------------------------------------------------------------------------------------
# Each suite ends with one summary line. The node test runs keep their TAP in build/test-*.tap and print
# "NAME: N passed, N failed" (the failing tests' details above it when any fail): client/test/summarize.mjs.
SUMMARIZE := node client/test/summarize.mjs

test: test-python test-client lint
	$(SUMMARIZE) --name browser --log $(BUILD)/test-browser.tap -- $(MAKE) --no-print-directory test-browser

test-python: $(STAMP) client/node_modules/.package-lock.json
	$(PY) -m pytest -q

test-client: $(STAMP) client/node_modules/.package-lock.json
	$(SUMMARIZE) --name client --log $(BUILD)/test-client.tap -- npm --prefix client test --silent
	$(SUMMARIZE) --name bench-peer --log $(BUILD)/test-bench-peer.tap -- node --test bench/first_answer/peer.test.mjs
	cd client && npm run --silent typecheck

lint: $(STAMP)
	$(VENV)/bin/ruff check pipeline tests scripts bench fuzz
	$(VENV)/bin/ruff format --check --quiet pipeline tests scripts bench fuzz
	$(VENV)/bin/mypy

# --- sidecars as pattern rules ----------------------------------------------------------------------
ifdef MAPS
OUT ?= $(BUILD)/sidecars
SIDECAR_MANIFESTS := $(patsubst $(MAPS)/%.bsp,$(OUT)/%/manifest.json,$(wildcard $(MAPS)/*.bsp))
LEAFCUBE_SOURCES := $(shell find pipeline/leafcube -name '*.py')

# GAME_DIR=dir: the game folder the static props' models are looked up in (leafcube build --game-dir); a
# change of GAME_DIR rebuilds every map, a change of the model files under it does not (make clean OUT first).
SIDECAR_OPTIONS := --flavour $(FLAVOUR) --compress $(COMPRESS)$(if $(GAME_DIR), --game-dir $(GAME_DIR))
# The options of the last `make sidecars` into OUT, in OUT/.leafcube-options: rewritten (a new mtime, so
# every sidecar is rebuilt) when FLAVOUR or COMPRESS change. Read here, written only by its recipe (make -n
# writes nothing). Missing (the first make run into OUT), it is made with an old mtime, order-only: the
# sidecars already there are taken as built with these options.
OPTIONS_FILE := $(OUT)/.leafcube-options
RECORDED_OPTIONS := $(strip $(shell cat '$(OPTIONS_FILE)' 2>/dev/null))
ifeq ($(RECORDED_OPTIONS),)
OPTIONS_PREREQ :=
OPTIONS_ORDER := $(OPTIONS_FILE)
$(OPTIONS_FILE):
	@mkdir -p $(@D)
	@printf '%s\n' '$(SIDECAR_OPTIONS)' > $@
	@touch -t 200001010000 $@
else
OPTIONS_PREREQ := $(OPTIONS_FILE)
OPTIONS_ORDER :=
ifneq ($(RECORDED_OPTIONS),$(SIDECAR_OPTIONS))
.PHONY: $(OPTIONS_FILE)
$(OPTIONS_FILE):
	@echo "sidecars: options changed ($(RECORDED_OPTIONS) -> $(SIDECAR_OPTIONS)): rebuilding every map in $(OUT)"
	@printf '%s\n' '$(SIDECAR_OPTIONS)' > $@
endif
endif

sidecars: $(SIDECAR_MANIFESTS)

# The manifest is written last inside the atomic folder swap, so its mtime marks a whole build.
$(OUT)/%/manifest.json: $(MAPS)/%.bsp $(LEAFCUBE_SOURCES) $(OPTIONS_PREREQ) | $(STAMP) $(OPTIONS_ORDER)
	$(LEAFCUBE) build $< -o $(OUT)/$* $(SIDECAR_OPTIONS) -q
else
sidecars:
	@echo "usage: make sidecars MAPS=dir-of-bsp-files OUT=output-dir [FLAVOUR=auto|hdr|ldr] [COMPRESS=none|zstd] [GAME_DIR=dir]" >&2
	@exit 2
endif

# --- benchmarks (bench/run.py; about 10 minutes; generated maps cached in bench/.cache/) -------------
bench:
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test,bench]' \
		|| { $(PY) -m pip install --quiet --disable-pip-version-check -e '.[test]' && $(PY) bench/install_peers.py; }
	test -d client/node_modules || (cd client && npm ci --no-audit --no-fund --loglevel=error) \
		|| echo "bench: client dependencies not installed; the client rows will say so" >&2
	$(MAKE) --no-print-directory chromium || echo "bench: no Chromium; the browser rows will say why they were not measured" >&2
	$(PY) bench/run.py

clean:
	rm -rf $(BUILD)

# The sidecar format is declared once (pipeline/leafcube/sidecar/format.py); this rewrites its copies.
generate: $(STAMP)
	$(PY) scripts/generate.py

# --- the cubes against the walls: rank correlation of each cube face with the lightmaps it faces --------
# A diagnostic (scripts/consistency.py): the table on stdout and in bench/consistency.md (results.md links to it).
.PHONY: consistency
consistency: $(STAMP)
	$(PY) scripts/consistency.py $(if $(MAPS),$(MAPS)) --output bench/consistency.md

# --- the whole loop on every shared map: build, JS client lookups, replay against the BSP -----------
.PHONY: verify
verify: $(STAMP) client/node_modules/.package-lock.json
	$(PY) scripts/verify_maps.py

# --- three.js: the viewer and the real-browser test (client/viewer, client/test/browser) -------------------
# `make view [MAP=path/to/map.bsp] [PORT=8000]` builds the map's sidecar into build/view/<map>/ and serves the
# viewer on 127.0.0.1 (default MAP: the built-in sample map). `make test-browser` installs Debian's chromium when
# /usr/bin/chromium is missing, then renders in headless Chromium and compares pixels (build/browser/).
.PHONY: view test-browser
MAP ?= $(SAMPLE_BSP)
PORT ?= 8000
VIEW_SIDECAR = $(BUILD)/view/$(basename $(notdir $(MAP)))
# What the server suggests when PORT is taken: this command again ({port}: a free port), with the MAP given.
VIEW_AGAIN = make view$(if $(filter-out file,$(origin MAP)), MAP=$(MAP)) PORT={port}

# The world beside the sidecar: build/view/<map>.glb (leafcube preview). The sample map is viewed with walls (its
# rooms' walls lit by their own cubes, leafcube.testing.faces), written to build/view/leafcube_sample.bsp.
VIEW_BSP = $(if $(filter $(SAMPLE_BSP),$(MAP)),$(BUILD)/view/leafcube_sample.bsp,$(MAP))
VIEW_WORLD = $(VIEW_SIDECAR).glb

view: $(STAMP) client/node_modules/.package-lock.json
	@if [ "$(MAP)" = "$(SAMPLE_BSP)" ]; then $(PY) -m leafcube.testing.faces $(VIEW_BSP); fi
	$(LEAFCUBE) build $(VIEW_BSP) -o $(VIEW_SIDECAR) --flavour $(FLAVOUR) -q
	$(LEAFCUBE) preview $(VIEW_BSP) -o $(VIEW_WORLD) --flavour $(FLAVOUR) -q
	node client/viewer/server.mjs --sidecar $(VIEW_SIDECAR) --world $(VIEW_WORLD) --port $(PORT) --port-hint '$(VIEW_AGAIN)'

# Chromium: CHROMIUM=path uses another build (no install). When missing, Debian's chromium and only what it depends
# on (no recommends: headless rendering uses the SwiftShader WebGL bundled in the package) are installed with apt;
# apt waits up to 10 minutes for another apt or dpkg to finish (dpkg's lock by DPkg::Lock::Timeout; the package
# lists' lock, which apt-get update cannot wait for, by retrying every 10 s). Nothing else is upgraded on purpose.
DEBIAN_CHROMIUM := /usr/bin/chromium
CHROMIUM ?= $(DEBIAN_CHROMIUM)
APT_GET := DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=600
.PHONY: chromium
chromium:
	@test -x $(CHROMIUM) || { \
	  [ "$(CHROMIUM)" = "$(DEBIAN_CHROMIUM)" ] || { echo "chromium: CHROMIUM=$(CHROMIUM) is not an executable" >&2; exit 1; }; \
	  echo "chromium: $(CHROMIUM) is missing: installing Debian's chromium and the packages it depends on," \
	    "nothing else (apt-get install --no-install-recommends chromium; apt lists them below)"; \
	  updated=no; \
	  for try in $$(seq 60); do \
	    if out=$$($(APT_GET) update 2>&1); then updated=yes; break; fi; \
	    case "$$out" in \
	      *"Could not get lock"*) echo "chromium: another apt holds the package lists; waiting ($$try/60)";; \
	      *) printf '%s\n' "$$out" >&2; exit 1;; \
	    esac; \
	    sleep 10; \
	  done; \
	  [ $$updated = yes ] || { echo "chromium: apt's package lists stayed locked for 10 minutes" >&2; exit 1; }; \
	  $(APT_GET) install -y --no-install-recommends chromium; \
	}

test-browser: $(STAMP) client/node_modules/.package-lock.json chromium
	cd client && LEAFCUBE_CHROMIUM=$(CHROMIUM) node --test --test-concurrency=1 test/browser/*.test.mjs

# --- fuzzing: coverage-guided atheris (libFuzzer) runs of the BSP reader, FUZZ_SECONDS long -----------------
# Installs the `fuzz` extra (atheris) into the venv, writes the seed corpus to build/fuzz/corpus (libFuzzer
# adds what it finds there), and saves any crash, hang (a case over 10 s) or over-allocation (RSS over
# FUZZ_RSS_MB) as build/fuzz/crash-*, timeout-*, oom-*. "Done N runs" at the end: N cases ran clean.
# atheris itself grows about 0.4 KB a run (600 MB after 15 minutes): raise FUZZ_RSS_MB for runs over an hour.
FUZZ_SECONDS ?= 60
FUZZ_RSS_MB ?= 2048
FUZZ_DIR := $(BUILD)/fuzz
.PHONY: fuzz
fuzz: $(STAMP)
	$(PY) -c "import atheris" 2>/dev/null || $(PY) -m pip install --quiet --disable-pip-version-check -e '.[test,fuzz]'
	$(PY) fuzz/fuzz_bsp.py --make-corpus $(FUZZ_DIR)/corpus
	$(PY) fuzz/fuzz_bsp.py $(FUZZ_DIR)/corpus -max_total_time=$(FUZZ_SECONDS) -timeout=10 \
		-rss_limit_mb=$(FUZZ_RSS_MB) -print_final_stats=1 -artifact_prefix=$(FUZZ_DIR)/
	$(PY) fuzz/fuzz_props_files.py --make-corpus $(FUZZ_DIR)/props-corpus
	$(PY) fuzz/fuzz_props_files.py $(FUZZ_DIR)/props-corpus -max_total_time=$(FUZZ_SECONDS) -timeout=10 \
		-rss_limit_mb=$(FUZZ_RSS_MB) -print_final_stats=1 -artifact_prefix=$(FUZZ_DIR)/props-
