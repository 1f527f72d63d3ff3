# Two commands do everything on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out

.PHONY: demo test test-fast bench pcl sysdeps clean FORCE

# Open3D's wheel links against libusb-1.0; install it when missing and we are root.
sysdeps:
	@if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then \
	  if [ "$$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing libusb-1.0-0 (needed by Open3D)"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0 >/dev/null; \
	  else \
	    echo "error: Open3D needs the system library libusb-1.0 (Debian/Ubuntu: apt-get install libusb-1.0-0)" >&2; exit 1; \
	  fi; \
	fi

# The editable install is a tree of links under build/ with the installed layout
# (graspling -> core/, graspling/perception -> perception/, ...), so `graspling` is a regular package
# on sys.path, as after a plain install. A new or removed module needs the tree
# rebuilt: MODULES is rewritten only when the list of package files changes.
PACKAGES := core perception grasping concepts memory sim evaluation
MODULES := $(VENV)/.modules

$(MODULES): FORCE
	@mkdir -p $(VENV)
	@find $(PACKAGES) -name '*.py' -not -path '*/__pycache__/*' | LC_ALL=C sort > $@.new
	@cmp -s $@.new $@ && rm -f $@.new || mv $@.new $@

$(STAMP): pyproject.toml $(MODULES)
	@$(MAKE) --no-print-directory sysdeps
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]' --config-settings editable_mode=strict
	@touch $(STAMP)

FORCE:

demo: $(STAMP)
	$(VENV)/bin/graspling demo --out $(OUT)/demo

test: $(STAMP)
	$(VENV)/bin/pytest -n 2 --dist loadfile -q

test-fast: $(STAMP)
	$(VENV)/bin/pytest -n 2 --dist loadfile -q -m "not slow"

# The perception benchmark compiles and runs the PCL peer beside Graspling when
# pkg-config finds PCL; install it when missing and we are root (only the benchmarks need it).
pcl:
	@if ! pkg-config --exists pcl_common 2>/dev/null; then \
	  if [ "$$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing libpcl-dev, g++ and pkg-config for the PCL peer (a few minutes)"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libpcl-dev g++ pkg-config >/dev/null; \
	  else \
	    echo "note: PCL not found; benchmarks/perception.py will skip the PCL peer (apt-get install libpcl-dev)"; \
	  fi; \
	fi

bench: $(STAMP) pcl
	@for b in benchmarks/*.py; do echo "== $$b"; $(PY) $$b --out $(OUT)/bench || exit 1; done

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache build
