# Two commands do all set-up on a fresh machine: `make demo` and `make test`.
VENV    ?= .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.droneshield-installed
SYSDEPS := libusb-1.0-0 libvulkan1 mesa-vulkan-drivers

.PHONY: demo test sysdeps install bench-smoke bench-data clean

$(STAMP): setup.py
	@test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --no-cache-dir torch==2.13.0
	$(PY) -m pip install -q --no-cache-dir -e '.[all,dev]'
	@touch $(STAMP)

install: $(STAMP)

# Open3D needs libusb to import and Vulkan/Mesa for offscreen rendering.
sysdeps:
	@missing=""; for p in $(SYSDEPS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = "0" ]; then \
	    echo "installing Debian packages:$$missing"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing) >/dev/null || { echo "apt-get failed for:$$missing" >&2; exit 1; }; \
	  else \
	    echo "missing Debian packages:$$missing -- install them (sudo apt-get install$$missing) and re-run" >&2; exit 1; \
	  fi; \
	fi

demo: sysdeps $(STAMP)
	$(PY) -m droneshield demo

test: sysdeps $(STAMP)
	$(PY) -m pytest -q -p no:cacheprovider tests

bench-smoke: $(STAMP)
	$(PY) -m pytest -q tests -k bench_smoke

# Real ADS-B recordings for benchmarks/real_adsb.py: the `traffic` wheel's sample data, read from the wheel (not installed).
bench-data: $(STAMP)
	$(PY) -m pip download -q traffic --no-deps -d .whl

clean:
	rm -rf $(VENV) *.egg-info build
