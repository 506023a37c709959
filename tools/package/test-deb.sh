#!/usr/bin/env bash
# Builds the Debian package and checks it on this machine (needs root; tools/test.sh runs it
# when it is root, as CI is): dpkg -i installs it, the `dgv` user exists, `dgvd --check`
# passes on the installed config, systemd-analyze verifies the installed unit and scores its
# exposure at most 2.0, then dpkg --purge removes every file and the user. lintian first: 0
# errors, 0 warnings.
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
if [ "$(id -u)" != 0 ]; then
  echo "package test skipped: it installs a package and needs root (CI runs it as root)"
  exit 0
fi
if dpkg -s dgv >/dev/null 2>&1; then
  echo "package test: a dgv package is already installed here; not touching it" >&2
  exit 1
fi
deb=$(bash "$root/tools/package/build-deb.sh" | tail -1)
# As a Debian packager would check it: no lintian error or warning.
if ! findings=$(lintian --fail-on error,warning "$deb" 2>&1); then
  echo "$findings" >&2
  echo "package test: lintian reports the findings above" >&2
  exit 1
fi
trap 'dpkg --purge dgv >/dev/null 2>&1 || true' EXIT
dpkg -i "$deb" >/dev/null
fail() { echo "package test: $*" >&2; exit 1; }
for f in /usr/bin/dgvd /usr/bin/dgv /etc/dgv/dgvd.toml /usr/share/dgv/robots/dual_panda.urdf \
         /usr/share/dgv/models/dgv_lift.safetensors /lib/systemd/system/dgvd.service \
         /lib/udev/rules.d/60-dgv-cpu-dma-latency.rules; do
  [ -e "$f" ] || fail "$f not installed"
done
grep -qx /etc/dgv/dgvd.toml /var/lib/dpkg/info/dgv.conffiles || fail "/etc/dgv/dgvd.toml is not a conffile"
getent passwd dgv >/dev/null || fail "no dgv user"
getent group dgv >/dev/null || fail "no dgv group"
getent group dgv-clients >/dev/null || fail "no dgv-clients group"
id -nG dgv | tr ' ' '\n' | grep -qx dgv-clients || fail "dgv is not in dgv-clients"
grep -q '^directory = "/run/dgv"$' /etc/dgv/dgvd.toml || fail "the installed config does not use /run/dgv"
DGV_CONFIG_DIR=/etc/dgv /usr/bin/dgvd --config /etc/dgv/dgvd.toml --check || fail "dgvd --check on the installed config"
unit=/lib/systemd/system/dgvd.service
grep -q '^ExecStart=/usr/bin/dgvd --config /etc/dgv/dgvd.toml$' "$unit" || fail "the unit does not start the packaged dgvd"
verify=$(systemd-analyze verify "$unit" 2>&1) || fail "systemd-analyze verify: $verify"
if echo "$verify" | grep -q .; then echo "systemd-analyze verify said: $verify"; fi
score=$(systemd-analyze security --offline=true "$unit" 2>/dev/null | sed -n 's/.*Overall exposure level for .*: \([0-9.]*\).*/\1/p')
[ -n "$score" ] || fail "no exposure score from systemd-analyze security"
awk -v s="$score" 'BEGIN { exit !(s <= 2.0) }' || fail "exposure $score > 2.0"
dpkg --purge dgv >/dev/null
trap - EXIT
for f in /usr/bin/dgvd /usr/bin/dgv /etc/dgv/dgvd.toml /lib/systemd/system/dgvd.service /usr/share/dgv; do
  [ ! -e "$f" ] || fail "$f left after dpkg --purge"
done
! getent passwd dgv >/dev/null || fail "the dgv user is left after purge"
! getent group dgv-clients >/dev/null || fail "the dgv-clients group is left after purge"
echo "package test: $(basename "$deb") installs, checks (exposure $score), verifies and purges cleanly"
