#!/usr/bin/env bash
# Install the companion as a systemd service, and start it: one command on the companion computer.
#
#   sudo deploy/install.sh dist/terrain_lookahead-0.1.0-py3-none-any.whl [WHEEL_DIR]
#
# Creates the `companion` user (in `dialout` for the serial port), a venv in /opt/terrain-companion with
# the wheel (WHEEL_DIR: a --find-links directory of dependency wheels for an offline machine), the config
# /etc/terrain-companion/companion.toml (kept if it exists), /etc/default/terrain-companion for
# COMPANION_* overrides, the unit, and runs `systemctl enable --now terrain-companion`.
set -euo pipefail
WHEEL=${1:?usage: sudo deploy/install.sh WHEEL [WHEEL_DIR]}
WHEEL_DIR=${2:-}
HERE=$(cd "$(dirname "$0")" && pwd)
PREFIX=${PREFIX:-/opt/terrain-companion}
ETC=${ETC:-/etc/terrain-companion}
UNIT_DIR=${UNIT_DIR:-/etc/systemd/system}
DEFAULTS=${DEFAULTS:-/etc/default/terrain-companion}
PYTHON=${PYTHON:-python3}
# START=0 CREATE_USER=0 with the paths above in a scratch directory: what the tests run
START=${START:-1}
CREATE_USER=${CREATE_USER:-1}

if [ "$CREATE_USER" = 1 ]; then
    id companion >/dev/null 2>&1 || useradd --system --home-dir "$PREFIX" --shell /usr/sbin/nologin companion
    if getent group dialout >/dev/null; then usermod -a -G dialout companion; fi
fi
"$PYTHON" -m venv "$PREFIX"
if [ -n "$WHEEL_DIR" ]; then
    "$PREFIX/bin/pip" install --no-index --find-links "$WHEEL_DIR" "$WHEEL"
else
    "$PREFIX/bin/pip" install "$WHEEL"
fi
install -d "$ETC" "$PREFIX/share/docs"
[ -f "$ETC/companion.toml" ] || install -m 0644 "$HERE/companion-pi.toml" "$ETC/companion.toml"
[ -f "$DEFAULTS" ] || printf '# COMPANION_<SECTION>_<KEY>=value overrides %s\n' "$ETC/companion.toml" \
    > "$DEFAULTS"
if [ -f "$HERE/../docs/deploy.md" ]; then install -m 0644 "$HERE/../docs/deploy.md" "$PREFIX/share/docs/"; fi
install -m 0644 "$HERE/terrain-companion.service" "$UNIT_DIR/terrain-companion.service"
"$PREFIX/bin/companion" --version
if [ "$START" = 1 ]; then
    systemctl daemon-reload
    systemctl enable --now terrain-companion
    systemctl --no-pager status terrain-companion || true
fi
