# labkit: two commands for students and TAs (`make lab`, `make test`), a few for developers.
# Every target bootstraps .venv/ with python3 -m venv and an editable install pinned by
# constraints.txt; the install is redone when pyproject.toml or constraints.txt change.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.labkit-installed
ROOT_FLAG := $(if $(filter 0,$(shell id -u)),--allow-root,)

.PHONY: lab test bench notebooks solutions lock lint clean help

help:
	@echo "make lab    start JupyterLab on notebooks/ (creates .venv/ on first use)"
	@echo "make test   run every test: unit tests, solution and student notebooks"
	@echo "make bench  run the benchmarks (ratios against a baseline measured alongside)"
	@echo "make notebooks  regenerate notebooks/ from solutions/"
	@echo "make lock   re-pin constraints.txt from the current .venv"

$(STAMP): pyproject.toml constraints.txt
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "labkit needs Python 3.11 or newer; $(PYTHON) is " + sys.version.split()[0])'
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[test]'
	@# nbgrader is installed for its preprocessors only: keep its menus and server out of the
	@# students' JupyterLab, and do not ask for news over a closed network
	@$(VENV)/bin/jupyter labextension disable --level=sys_prefix @jupyter/nbgrader >/dev/null 2>&1
	@for ext in formgrader validate_assignment assignment_list course_list; do \
	  $(VENV)/bin/jupyter server extension disable --sys-prefix nbgrader.server_extensions.$$ext >/dev/null 2>&1; done
	@mkdir -p $(VENV)/share/jupyter/lab/settings
	@echo '{"@jupyterlab/apputils-extension:notification": {"fetchNews": "false"}}' \
	  > $(VENV)/share/jupyter/lab/settings/overrides.json
	@# printed lines wrap between words, not mid-word: the lab's custom.css (binder/custom/)
	@mkdir -p $(VENV)/etc/jupyter/jupyter_server_config.d
	@printf '{"LabApp": {"custom_css": true}, "ServerApp": {"tornado_settings": %s}}\n' \
	  '{"static_custom_path": ["$(CURDIR)/binder/custom"]}' \
	  > $(VENV)/etc/jupyter/jupyter_server_config.d/labkit-custom-css.json
	@touch $(STAMP)

lab: $(STAMP)
	$(VENV)/bin/jupyter lab --ServerApp.root_dir=notebooks $(ROOT_FLAG)

test: $(STAMP)
	$(VENV)/bin/ruff check --no-cache labkit tests benchmarks solutions notebooks
	@# one run: unit tests, solutions/ (stored outputs compared, tests/nbval_sanitize.cfg) and
	@# notebooks/ (run end to end), configured in conftest.py and pyproject.toml; one worker
	@# per core, each test file (each notebook) whole on one worker
	$(PY) -m pytest -p no:cacheprovider --nbval -n auto --dist loadfile

bench: $(STAMP)
	$(PY) -m benchmarks

notebooks: $(STAMP)
	$(PY) -m labkit.release solutions notebooks

lint: $(STAMP)
	$(VENV)/bin/ruff check --no-cache labkit tests benchmarks solutions notebooks

lock: $(STAMP)
	$(PY) -m pip freeze --exclude-editable --exclude labkit > constraints.txt

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis

solutions: $(STAMP)
	cd solutions && ../$(VENV)/bin/jupyter nbconvert --to notebook --execute --inplace *.ipynb

.PHONY: data
data: $(STAMP)
	$(PY) -m labkit.datasets
