#!/usr/bin/env bash
# Builds the Debian package of dgv with dpkg-deb (Debian's own packager) from the release
# binaries: target/debian/dgv_<version>_<arch>.deb.
#   bash tools/package/build-deb.sh            # builds dgvd and dgv first
# Contents: /usr/bin/{dgvd,dgv}; /etc/dgv/dgvd.toml (the embedded default, robot path made
# absolute; a conffile, kept across upgrades); the URDFs and the shipped model under
# /usr/share/dgv; the systemd unit in /lib/systemd/system (and a tmpfiles.d entry for
# /tmp/iceoryx2); a udev rule giving the `dgv` group /dev/cpu_dma_latency; a postinst that
# creates the `dgv` system user and group and the `dgv-clients` group (who may exchange
# messages with dgvd: README, "Who may talk to dgvd"). The service is not enabled or started by the package: an operator
# decides when a planner may move the arms (`systemctl enable --now dgvd`).
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
cd "$root"
cargo build --release --quiet -p dgvd -p dgv-tools
version=$(sed -n 's/^version = "\(.*\)"/\1/p' Cargo.toml | head -1)
arch=$(dpkg --print-architecture)
stage="$root/target/debian/stage"
rm -rf "$stage"
install -d "$stage/DEBIAN" "$stage/usr/bin" "$stage/etc/dgv" "$stage/usr/share/dgv/robots" \
  "$stage/usr/share/dgv/models" "$stage/lib/systemd/system" "$stage/usr/share/doc/dgv"
install -m 755 target/release/dgvd target/release/dgv "$stage/usr/bin/"
# As dh_strip does: no symbols, no .comment or .note sections (the build keeps debug info).
strip --strip-unneeded --remove-section=.comment --remove-section=.note "$stage/usr/bin/dgvd" "$stage/usr/bin/dgv"
# Manual pages rendered from the clap definitions (dgv manpages, dgvd --manpage).
man="$stage/usr/share/man/man1"
install -d "$man"
target/release/dgv manpages "$man"
target/release/dgvd --manpage > "$man/dgvd.1"
gzip -9n "$man"/*.1
# The service's access model: its files in /run/dgv (the unit's RuntimeDirectory=), shared
# with the dgv-clients group.
sed -e 's|^urdf = "robots/|urdf = "/usr/share/dgv/robots/|' -e 's|^directory = ""|directory = "/run/dgv"|' \
  configs/dual_panda.toml > "$stage/etc/dgv/dgvd.toml"
grep -q '^urdf = "/usr/share/dgv/robots/dual_panda.urdf"' "$stage/etc/dgv/dgvd.toml"
grep -q '^directory = "/run/dgv"' "$stage/etc/dgv/dgvd.toml"
install -m 644 configs/robots/*.urdf "$stage/usr/share/dgv/robots/"
install -m 644 configs/models/dgv_lift.safetensors "$stage/usr/share/dgv/models/"
install -m 644 configs/systemd/dgvd.service "$stage/lib/systemd/system/"
install -m 644 README.md "$stage/usr/share/doc/dgv/README.md"
# Packagers set DGV_MAINTAINER to themselves; the default is the project's placeholder.
maintainer=${DGV_MAINTAINER:-"dgv developers <dgv@example.org>"}
# The date of the commit built (reproducible), else now.
date=$(git -C "$root" log -1 --format=%aD 2>/dev/null || date -R)
cat > "$stage/usr/share/doc/dgv/copyright" <<COPYRIGHT
Format: https://www.debian.org/doc/packaging-manuals/copyright-format/1.0/
Upstream-Name: dgv
Source: the dgv repository (LICENSE at its top level)

Files: *
Copyright: 2026 the dgv developers
License: Apache-2.0
 Licensed under the Apache License, Version 2.0 (the "License"); you may not use this
 software except in compliance with the License. You may obtain a copy of the License at
 http://www.apache.org/licenses/LICENSE-2.0
 .
 Unless required by applicable law or agreed to in writing, software distributed under the
 License is distributed on an "AS IS" BASIS, WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND,
 either express or implied. See the License for the specific language governing permissions
 and limitations under the License.
 .
 On Debian systems, the complete text of the Apache License 2.0 is in
 /usr/share/common-licenses/Apache-2.0.
COPYRIGHT
{
  echo "dgv ($version) unstable; urgency=medium"
  echo
  echo "  * Release $version of dgvd and dgv."
  echo
  echo " -- $maintainer  $date"
} | gzip -9n > "$stage/usr/share/doc/dgv/changelog.gz"
# iceoryx2's registry directory, which the unit's ReadWritePaths names, after every boot.
install -d "$stage/usr/lib/tmpfiles.d"
echo 'd /tmp/iceoryx2 1777 root root -' > "$stage/usr/lib/tmpfiles.d/dgv.conf"
# The `dgv` group may hold the CPUs' wake-up latency (realtime.cpu_dma_latency_us).
install -d "$stage/lib/udev/rules.d"
echo 'KERNEL=="cpu_dma_latency", GROUP="dgv", MODE="0660"' > "$stage/lib/udev/rules.d/60-dgv-cpu-dma-latency.rules"
echo /etc/dgv/dgvd.toml > "$stage/DEBIAN/conffiles"
size_kb=$(du -sk --exclude=DEBIAN "$stage" | cut -f1)
cat > "$stage/DEBIAN/control" <<CONTROL
Package: dgv
Version: $version
Architecture: $arch
Maintainer: $maintainer
Depends: libc6, libstdc++6, libgcc-s1, adduser
Installed-Size: $size_kb
Section: misc
Priority: optional
Description: real-time dual-arm task planner (DGV) daemon and its tools
 dgvd reads joint states, perception priors and task commands from shared memory
 (iceoryx2), plans with the DGV graph network, filters for safety and publishes
 time-parameterized action increments for the arm drivers.
CONTROL
cat > "$stage/DEBIAN/postinst" <<'POSTINST'
#!/bin/sh
set -e
if [ "$1" = configure ]; then
  if ! getent group dgv >/dev/null; then addgroup --quiet --system dgv >/dev/null; fi
  if ! getent group dgv-clients >/dev/null; then addgroup --quiet --system dgv-clients >/dev/null; fi
  if ! getent passwd dgv >/dev/null; then
    adduser --quiet --system --ingroup dgv --no-create-home --home /nonexistent --shell /usr/sbin/nologin dgv >/dev/null
  fi
  adduser --quiet dgv dgv-clients >/dev/null
  if command -v systemd-tmpfiles >/dev/null; then systemd-tmpfiles --create dgv.conf || true; fi
  if command -v udevadm >/dev/null && [ -d /run/udev ]; then
    udevadm control --reload-rules || true
    udevadm trigger --sysname-match=cpu_dma_latency || true
  fi
  if [ -d /run/systemd/system ]; then systemctl daemon-reload || true; fi
fi
POSTINST
cat > "$stage/DEBIAN/postrm" <<'POSTRM'
#!/bin/sh
set -e
if [ -d /run/systemd/system ]; then systemctl daemon-reload || true; fi
if [ "$1" = purge ]; then
  if getent passwd dgv >/dev/null; then deluser --quiet --system dgv >/dev/null || true; fi
  if getent group dgv >/dev/null; then delgroup --quiet --system dgv >/dev/null || true; fi
  if getent group dgv-clients >/dev/null; then delgroup --quiet --system dgv-clients >/dev/null || true; fi
fi
POSTRM
cat > "$stage/DEBIAN/prerm" <<'PRERM'
#!/bin/sh
set -e
if [ -d /run/systemd/system ] && systemctl is-active --quiet dgvd; then systemctl stop dgvd || true; fi
PRERM
chmod 755 "$stage/DEBIAN/postinst" "$stage/DEBIAN/postrm" "$stage/DEBIAN/prerm"
out="$root/target/debian/dgv_${version}_${arch}.deb"
dpkg-deb --root-owner-group --build "$stage" "$out" >/dev/null
echo "$out"
