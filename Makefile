# Raycal: `make run` opens the workbench (its welcome page offers the bundled demo);
# `make test` runs every test, the installed wheel's self-test included.
# Both create .venv when it is missing and install what they need (Python packages
# into .venv; the few Debian packages the GUI needs, only where absent).
# `make wheel` builds dist/raycal-*.whl; `make installer` the desktop bundle dist/raycal/.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.raycal-installed
# Debian packages the Qt/VTK GUI needs: Mesa (OpenGL for the 3D view), Xvfb for
# headless screenshots and tests, the xcb libraries of Qt's X11 platform plugin.
APT_PKGS := libgl1 libegl1 libgl1-mesa-dri libglx-mesa0 libxkbcommon-x11-0 libdbus-1-3 \
            libfontconfig1 libxcb-cursor0 libxcb-icccm4 libxcb-keysyms1 libxcb-image0 \
            libxcb-render-util0 libxcb-xinerama0 libxcb-shape0 xvfb xauth

WHEEL_DIR := build/wheel

.PHONY: run test wheel wheel-test installer sysdeps venv screenshots bench clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

venv: $(STAMP)

sysdeps:
	@missing=$$(for p in $(APT_PKGS); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages: $$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

run: sysdeps $(STAMP)
	@if [ -n "$$DISPLAY$$WAYLAND_DISPLAY" ]; then $(VENV)/bin/raycal; \
	else echo "no display found: running the workbench on a virtual screen (xvfb-run)"; \
	  xvfb-run -a -s "-screen 0 1920x1080x24" $(VENV)/bin/raycal; fi

# the import contracts, the wheel installed outside the source tree and its self-test,
# then pytest (tests/installer checks that wheel's contents against resources/)
test: sysdeps $(STAMP) wheel-test
	$(VENV)/bin/lint-imports
	RAYCAL_WHEEL=$$(ls $(WHEEL_DIR)/raycal-*.whl) QT_QPA_PLATFORM=offscreen OPENBLAS_NUM_THREADS=1 \
	  OMP_NUM_THREADS=1 $(PY) -m pytest

# the wheel (sdist and wheel in dist/, as a release would be built)
wheel: $(STAMP)
	$(PY) -m build --outdir dist .

# a wheel for the test only (build/wheel/), installed into a fresh venv under /tmp whose
# dependencies come from .venv (installer/try_wheel.sh), then `raycal --self-test` there
wheel-test: $(STAMP)
	rm -rf $(WHEEL_DIR) && mkdir -p $(WHEEL_DIR)
	$(PY) -m build --wheel --outdir $(WHEEL_DIR) . > $(WHEEL_DIR)/build.log 2>&1 \
	  || { cat $(WHEEL_DIR)/build.log; exit 1; }
	OPENBLAS_NUM_THREADS=1 bash installer/try_wheel.sh $(WHEEL_DIR)/raycal-*.whl $(VENV)

# the PyInstaller one-folder desktop bundle dist/raycal/ (installer/README.md)
installer: sysdeps $(STAMP)
	$(PY) -m pip install --quiet pyinstaller
	$(PY) -m PyInstaller --noconfirm --distpath dist --workpath build/pyinstaller installer/raycal.spec
	QT_QPA_PLATFORM=offscreen dist/raycal/raycal --self-test

screenshots: sysdeps $(STAMP)
	xvfb-run -a -s "-screen 0 1920x1080x24" $(PY) -m app.screenshots docs/screenshots

bench: $(STAMP)
	@for b in benchmarks/*.py; do echo "## $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache
