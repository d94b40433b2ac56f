# Perspective Relief: build, lay out, test and demonstrate the QGIS plugin.
#
#   make deps    install the Debian packages this project needs (root; no-op when present)
#   make build   compile perspective_relief._core into plugin/ (only when native/ changed)
#   make plugin  lay out build/qgis-plugins/perspective_relief/ and dist/perspective_relief-VERSION.zip
#   make test    run the test suite against the laid-out plugin
#   make demo    render the Jacksboro sample DEM into build/demo/
#   make clean   remove everything the targets above made

PY := /usr/bin/python3
SHELL := /bin/bash

DEB_PACKAGES := qgis python3-qgis qgis-providers gdal-bin libgdal-dev python3-gdal \
	python3-numpy python3-pyproj python3-pybind11 pybind11-dev python3-dev \
	python3-pytest python3-hypothesis python3-matplotlib g++ make zip xvfb

VERSION := $(strip $(shell sed -n 's/^version[[:space:]]*=[[:space:]]*//p' metadata.txt 2>/dev/null | tr -d '\r'))

PLUGIN_ROOT := build/qgis-plugins
PLUGIN_OUT := $(PLUGIN_ROOT)/perspective_relief
PLUGIN_ZIP := dist/perspective_relief-$(VERSION).zip
CORE_STAMP := build/stamps/core

NATIVE_SOURCES := $(wildcard native/src/*.cpp native/src/*.hpp native/src/*.h \
	native/bindings/*.cpp native/bindings/*.hpp native/bindings/*.h \
	native/include/*.hpp native/include/*.h native/include/*/*.hpp native/include/*/*.h)
# The extension's file name depends on the interpreter, so the build is tracked by a
# stamp; a missing extension forces a rebuild even when the stamp is newer than the sources.
CORE_SO := $(wildcard plugin/_core*.so)

TEST_ENV := QT_QPA_PLATFORM=offscreen \
	XDG_RUNTIME_DIR=$(CURDIR)/build/xdg-runtime \
	QGIS_PLUGINPATH=$(CURDIR)/$(PLUGIN_ROOT) \
	QGIS_CUSTOM_CONFIG_PATH=$(CURDIR)/build/qgis-profile

.PHONY: all deps build plugin test demo clean FORCE

all: plugin

deps:
	@missing=""; \
	for pkg in $(DEB_PACKAGES); do \
		status="$$(dpkg-query -W -f='$${Status}' "$$pkg" 2>/dev/null || true)"; \
		[[ "$$status" == "install ok installed" ]] || missing="$$missing $$pkg"; \
	done; \
	if [[ -n "$$missing" ]]; then \
		if [[ "$$(id -u)" != 0 ]]; then \
			echo "Missing Debian packages:$$missing" >&2; \
			echo "Install them as root: apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends$$missing" >&2; \
			exit 1; \
		fi; \
		echo "Installing missing Debian packages:$$missing"; \
		apt-get update && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $$missing; \
	fi

build: $(CORE_STAMP)

# --force: setup.py lists no header dependencies, so distutils alone would not
# rebuild after a header change; make has already decided that a rebuild is due.
$(CORE_STAMP): setup.py $(NATIVE_SOURCES) $(if $(CORE_SO),,FORCE) | deps
	$(PY) setup.py build_ext --inplace --force
	@mkdir -p $(@D)
	@touch $@

plugin: $(CORE_STAMP) metadata.txt
	@[[ -n "$(VERSION)" ]] || { echo "metadata.txt has no version= line" >&2; exit 1; }
	rm -rf $(PLUGIN_OUT)
	mkdir -p $(PLUGIN_OUT) dist
	tar -C plugin --exclude=__pycache__ --exclude='*.py[co]' -cf - . | tar -C $(PLUGIN_OUT) -xf -
	cp metadata.txt $(PLUGIN_OUT)/
	for f in README.md LICENSE; do if [[ -f $$f ]]; then cp $$f $(PLUGIN_OUT)/; fi; done
	rm -f $(PLUGIN_ZIP) $(PLUGIN_ZIP).tmp
	cd $(PLUGIN_ROOT) && zip -qrX $(CURDIR)/$(PLUGIN_ZIP).tmp perspective_relief
	mv $(PLUGIN_ZIP).tmp $(PLUGIN_ZIP)
	@echo "plugin folder: $(PLUGIN_OUT)"
	@echo "plugin zip:    $(PLUGIN_ZIP)"

test: deps plugin
	@mkdir -p build/xdg-runtime && chmod 700 build/xdg-runtime
	$(TEST_ENV) $(PY) -m pytest tests -ra

demo: deps plugin
	$(PY) scripts/demo.py

clean:
	rm -rf build dist .pytest_cache *.egg-info
	rm -f plugin/_core*.so
	find plugin tests scripts -name __pycache__ -type d -prune -exec rm -rf {} +

FORCE:
