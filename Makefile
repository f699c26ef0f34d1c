# Every target works on a fresh clone: it creates .venv with Python 3.12 and installs the project
# (editable, with the test extra) when the venv is missing or pyproject.toml changed.

# python3.12 from PATH, else a pyenv-installed 3.12 (this machine's pyenv shim may not select it).
PYTHON312 ?= $(shell for p in python3.12 $(HOME)/.pyenv/versions/3.12*/bin/python3.12 /usr/bin/python3.12; do \
	$$p -c 'import sys; assert sys.version_info[:2] == (3, 12)' >/dev/null 2>&1 && { echo $$p; break; }; done)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= outputs/demo

.PHONY: setup test test-slow lint demo clean-venv reproduce reproduce-small

setup: $(STAMP)

$(STAMP): pyproject.toml
	@if [ -z "$(PYTHON312)" ]; then echo "error: Python 3.12 not found (tried python3.12 and ~/.pyenv/versions/3.12*)"; exit 1; fi
	@test -x $(PY) || $(PYTHON312) -m venv $(VENV)
	$(PY) -m pip install -q -e '.[test]'
	@touch $(STAMP)

lint: setup
	$(VENV)/bin/ruff check .

# The default suite (under 5 minutes on 2 cores); test-slow runs the longer end-to-end tests
# marked `slow` (several lerobot-train runs, DDP, sampled decoding, pinned-file regeneration).
test: setup
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q

test-slow: setup
	$(PY) -m pytest -q -m slow

demo: setup
	$(PY) -m lerobot_muvla.demo --out $(OUT)

# The full-scale run behind docs/RESULTS.md, then the report (docs/reproduce.md: profiles, output tree,
# wall time). Resumable: after an interruption run the same make command again. --keep-going: a failed
# step only blocks the steps that need it; the report is written from whatever exists, and make still
# fails if any step did. Overrides: make reproduce OUT=dir PROFILE=file ONLY=eval
PROFILE ?= policies/reproduce.json
RESULTS ?= docs/RESULTS.md
IMAGES ?= docs/images/results
ONLY ?= collect,build,train,eval

reproduce: OUT = outputs/reproduce
reproduce-small: OUT = outputs/reproduce_small
reproduce-small: PROFILE = policies/reproduce_small.json
reproduce-small: RESULTS = $(OUT)/RESULTS.md
reproduce-small: IMAGES = $(OUT)/images

reproduce reproduce-small: setup
	$(PY) -m lerobot_muvla.reproduce --profile $(PROFILE) --out $(OUT) --only $(ONLY) --keep-going; rc=$$?; \
	$(PY) -m lerobot_muvla.report $(OUT) --results $(RESULTS) --images $(IMAGES) && exit $$rc

clean-venv:
	rm -rf $(VENV)
