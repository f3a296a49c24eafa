# The two entry points of the README. Both set up what is missing first (scripts/bootstrap.sh).
SCENE ?= usd_scenes/whitted_1980.usda
OUT   ?= whitted_1980.png

.PHONY: render test lint setup

setup:
	@bash scripts/bootstrap.sh

render: setup
	.venv/bin/whitted render $(SCENE) -o $(OUT)

test: setup
	.venv/bin/ruff check .
	.venv/bin/python -m pytest -q -n auto --dist loadgroup

lint: setup
	.venv/bin/ruff check .
