# Set-up and the two jobs of the README's quick start. `make demo` and `make test` each do
# the whole set-up first, so either works on a fresh machine. Everything Python goes into a
# project virtual environment (.venv): Debian's own python3 refuses a system-wide pip install
# (PEP 668). `make PYTHON=python3.13 VENV=.venv313 test` runs the suite on another interpreter.
PYTHON ?= python3
VENV ?= .venv
BIN = $(VENV)/bin
# Mesa EGL: offscreen rendering; espeak-ng: speech; libportaudio2: the microphone backend;
# pulseaudio and the ALSA pulse plugin: the null-sink audio server the microphone test uses;
# libusb-1.0-0: pyrealsense2.
APT_PACKAGES = python3-venv python3-pip libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0 \
	libespeak-ng1 espeak-ng libportaudio2 pulseaudio pulseaudio-utils libasound2-plugins \
	libusb-1.0-0
export MUJOCO_GL ?= egl

.PHONY: system-packages install demo test test-twins bench shell

system-packages:
	@missing=$$(for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -z "$$missing" ]; then exit 0; fi; \
	if [ "$$(id -u)" = 0 ]; then \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	else \
		echo "missing Debian packages; run: sudo apt-get install -y $$missing"; exit 1; \
	fi

$(BIN)/python: | system-packages
	$(PYTHON) -m venv $(VENV)

install: system-packages $(BIN)/python
	$(BIN)/python -m pip install -q --disable-pip-version-check -e '.[test]'

demo: install
	$(BIN)/handover run --profile sim --scenario scenarios/delivered_red_cup.yaml

# franky-sim paces itself in real time: its quick set runs first, alone and one at a time
# (-n 0); then the rest of the suite on every core (pytest-xdist, -n auto in pyproject.toml;
# work stealing: an idle core takes tests queued for the other, so no long test ends alone).
# test-twins runs every other franky-sim test (about 10 minutes); CI runs both.
test: install
	$(BIN)/lint-imports --no-cache
	$(BIN)/python -m pytest -n 0 -m "franky_sim and not slow"
	$(BIN)/python -m pytest -m "not franky_sim" --dist worksteal

test-twins: install
	$(BIN)/python -m pytest -n 0 -m "franky_sim and slow"

bench: install
	$(BIN)/handover bench --json

# A shell with the project's environment: `handover` and `pytest` on PATH.
shell: install
	@echo "handover is $(BIN)/handover; type exit to leave"; \
	PATH="$(abspath $(BIN)):$$PATH" VIRTUAL_ENV="$(abspath $(VENV))" $${SHELL:-bash} -i
