# Raycal: `make run` opens the workbench on the bundled demo; `make test` runs every test.
# Both create .venv when it is missing and install what they need (Python packages
# into .venv; the few Debian packages the GUI needs, only where absent).

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.raycal-installed
# Debian packages the Qt/VTK GUI needs: Mesa (OpenGL for the 3D view), Xvfb for
# headless screenshots and tests, the xcb libraries of Qt's X11 platform plugin.
APT_PKGS := libgl1 libegl1 libgl1-mesa-dri libglx-mesa0 libxkbcommon-x11-0 libdbus-1-3 \
            libfontconfig1 libxcb-cursor0 libxcb-icccm4 libxcb-keysyms1 libxcb-image0 \
            libxcb-render-util0 libxcb-xinerama0 libxcb-shape0 xvfb xauth

.PHONY: run test sysdeps venv screenshots bench clean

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
	  xvfb-run -a -s "-screen 0 1600x1000x24" $(VENV)/bin/raycal; fi

test: sysdeps $(STAMP)
	$(VENV)/bin/lint-imports
	QT_QPA_PLATFORM=offscreen OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 $(PY) -m pytest

screenshots: sysdeps $(STAMP)
	xvfb-run -a -s "-screen 0 1600x1000x24" $(PY) -m app.screenshots docs/screenshots

bench: $(STAMP)
	@for b in benchmarks/*.py; do echo "## $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
