# Set-up and the two jobs of the README's quick start. `make demo` and `make test` each do
# the whole set-up first, so either works on a fresh machine.
PYTHON ?= python3
APT_PACKAGES = libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0 libespeak-ng1 espeak-ng
export MUJOCO_GL ?= egl

.PHONY: system-packages install demo test bench

system-packages:
	@missing=$$(for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -z "$$missing" ]; then exit 0; fi; \
	if [ "$$(id -u)" = 0 ]; then \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	else \
		echo "missing Debian packages; run: sudo apt-get install -y $$missing"; exit 1; \
	fi

install: system-packages
	$(PYTHON) -m pip install -q --disable-pip-version-check -e '.[test]'

demo: install
	handover run --profile sim --scenario scenarios/delivered_red_cup.yaml

test: install
	$(PYTHON) -m pytest

bench: install
	handover bench --json
