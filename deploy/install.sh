#!/usr/bin/env bash
# Install ActiveVital as systemd services on the robot or on the second computer.
#
#   sudo deploy/install.sh [--role robot|second-computer] [--destdir DIR] [--prefix DIR] [--no-venv]
#
#   --role      robot (default): the router and every service; second-computer: vision only
#   --destdir   install under DIR instead of / (packaging, tests): no user is created, nothing is
#               started, systemctl is not called
#   --prefix    where the virtualenv lives (default /opt/activevital; the units expect that path)
#   --no-venv   do not create the virtualenv (it exists, or a package provides it)
#
# It creates the system user `activevital`, a virtualenv at PREFIX/venv with this checkout installed,
# /etc/activevital/{activevital.env,zenoh/*.json5,certs/}, /var/lib/activevital, and the units in
# /etc/systemd/system. An existing /etc/activevital/activevital.env is never overwritten. The
# certificates are not made here: run scripts/gen-certs.sh (docs/deploy.md, "Certificates").
set -euo pipefail

role=robot
destdir=""
prefix=/opt/activevital
venv=1
while [ $# -gt 0 ]; do
  case "$1" in
    --role) role="$2"; shift 2 ;;
    --destdir) destdir="$2"; shift 2 ;;
    --prefix) prefix="$2"; shift 2 ;;
    --no-venv) venv=0; shift ;;
    -h|--help) sed -n '2,17p' "$0"; exit 0 ;;
    *) echo "install: unknown option $1 (see $0 --help)" >&2; exit 2 ;;
  esac
done
case "$role" in
  robot) units=(router radar-ingest camera vision controller arm vitals recorder); targets=(activevital.target) ;;
  second-computer) units=(vision); targets=(activevital-second-computer.target) ;;
  *) echo "install: --role must be robot or second-computer" >&2; exit 2 ;;
esac
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(dirname "$here")"
if [ -z "$destdir" ] && [ "$(id -u)" -ne 0 ]; then
  echo "install: run as root (or give --destdir to install into a folder)" >&2
  exit 1
fi
root="${destdir%/}"

if [ -z "$destdir" ] && ! id activevital >/dev/null 2>&1; then
  useradd --system --home-dir /var/lib/activevital --no-create-home --shell /usr/sbin/nologin \
    --comment "ActiveVital services" activevital
  # Radar and camera devices (USB, video) belong to these groups on Debian and Ubuntu.
  for group in dialout video plugdev; do
    getent group "$group" >/dev/null && usermod -a -G "$group" activevital
  done
fi

install -d -m 755 "$root/etc/activevital" "$root/etc/activevital/zenoh" "$root/etc/systemd/system" \
  "$root$prefix" "$root$prefix/docs"
install -d -m 750 "$root/etc/activevital/certs" "$root/var/lib/activevital" "$root/var/lib/activevital/recordings"

for unit in "${units[@]}"; do
  install -m 644 "$here/systemd/activevital-$unit.service" "$root/etc/systemd/system/"
done
for target in "${targets[@]}"; do
  install -m 644 "$here/systemd/$target" "$root/etc/systemd/system/"
done
if [ "$role" = robot ]; then
  install -m 644 "$here/zenoh/robot-router.json5" "$here/zenoh/robot-service.json5" "$root/etc/activevital/zenoh/"
  env_example="$here/activevital.env.example"
else
  install -m 644 "$here/zenoh/second-computer.json5" "$root/etc/activevital/zenoh/"
  env_example="$here/second-computer.env.example"
fi
if [ ! -e "$root/etc/activevital/activevital.env" ]; then
  install -m 640 "$env_example" "$root/etc/activevital/activevital.env"
else
  echo "install: kept the existing /etc/activevital/activevital.env (the new example: $env_example)"
fi
install -m 644 "$repo/docs/deploy.md" "$root$prefix/docs/deploy.md"

if [ "$venv" = 1 ]; then
  py="${PYTHON:-python3.11}"
  command -v "$py" >/dev/null 2>&1 || { echo "install: $py not found; set PYTHON=/path/to/python3.11" >&2; exit 1; }
  [ -x "$root$prefix/venv/bin/python" ] || "$py" -m venv "$root$prefix/venv"
  PIP_DISABLE_PIP_VERSION_CHECK=1 "$root$prefix/venv/bin/pip" install -q "$repo"
fi

if [ -z "$destdir" ]; then
  chown -R root:activevital "$root/etc/activevital"
  chown -R activevital:activevital "$root/var/lib/activevital"
  if command -v systemctl >/dev/null 2>&1 && [ -d /run/systemd/system ]; then
    systemctl daemon-reload
  fi
fi
echo "install: $role installed under ${destdir:-/}"
echo "next: edit /etc/activevital/activevital.env, put the certificates in /etc/activevital/certs"
if [ "$role" = robot ]; then
  echo "      then: systemctl enable --now activevital.target activevital-router.service activevital-<service>.service ..."
else
  echo "      then: systemctl enable --now activevital-second-computer.target activevital-vision.service"
fi
