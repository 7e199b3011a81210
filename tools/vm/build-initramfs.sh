#!/usr/bin/env bash
# Build the SocketCAN test guest from Debian packages: an ELF vmlinux (PVH,
# boots without the slow in-emulation XZ step) and an uncompressed initramfs
# with busybox-static, kmod, can-utils and the CAN + virtio-9p modules.
#
# Usage: tools/vm/build-initramfs.sh [--force]
# Prints the build directory (holding vmlinux, initramfs.cpio, kver) on stdout.
#
# Environment:
#   UHP_VM_CACHE       cache dir (default $HOME/.cache/uhp-vm): debs/ and build-*/
#   UHP_VM_KERNEL_PKG  kernel package (default: the cached one, else what
#                      linux-image-amd64 depends on; empty the cache to move on)
#
# Exit codes: 0 built or cached; 3 packages could not be fetched (no mirror);
# 1 any other error.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cache="${UHP_VM_CACHE:-$HOME/.cache/uhp-vm}"
debs="$cache/debs"
force=0
[[ "${1:-}" == "--force" ]] && force=1

log() { echo "build-initramfs: $*" >&2; }
die() { log "error: $*"; exit 1; }
nomirror() { log "cannot fetch Debian packages: $*"; exit 3; }

for tool in flock dpkg-deb xz od dd ldd find sha256sum; do
    command -v "$tool" >/dev/null || die "host tool '$tool' is missing"
done
mkdir -p "$debs"
# One builder at a time per cache (tests may start guests in parallel).
exec 9>"$cache/lock"
flock 9

# Modules the guest loads, and everything in their dependency closure.
modules=(vcan can-raw can-bcm can-gw 9p 9pnet_virtio virtio_pci)
# Userland packages; the kernel package is resolved below.
user_pkgs=(busybox-static kmod can-utils)

apt_updated="${UHP_VM_APT_UPDATED:-0}"  # set by run-all.sh after its own update
apt_update_once() {
    if [[ $apt_updated == 0 ]]; then
        apt_updated=1
        log "apt-get update"
        apt-get update -qq >&2 || return 1
    fi
}

resolve_kernel_pkg() {
    apt-cache depends linux-image-amd64 2>/dev/null \
        | sed -n 's/^ *Depends: \(linux-image-[0-9][^ ]*-amd64\)$/\1/p' | head -n1 || true
}

# Newest cached deb of a package, or nothing.
cached_deb() {
    ls -1 "$debs/$1"_*.deb 2>/dev/null | sort -V | tail -n1 || true
}

# Ensure a deb is in the cache; apt-get download needs a current package list.
fetch() {
    local pkg="$1"
    [[ -n "$(cached_deb "$pkg")" ]] && return 0
    log "downloading $pkg"
    if ! (cd "$debs" && apt-get download "$pkg" >&2 2>/dev/null); then
        apt_update_once || nomirror "apt-get update failed"
        (cd "$debs" && apt-get download "$pkg" >&2) || nomirror "apt-get download $pkg failed"
    fi
    [[ -n "$(cached_deb "$pkg")" ]] || die "apt-get download $pkg left no .deb in $debs"
}

# A cached kernel wins over asking apt (0.9 s per call) unless one is named.
kpkg="${UHP_VM_KERNEL_PKG:-}"
if [[ -z "$kpkg" ]]; then
    kdeb="$(ls -1 "$debs"/linux-image-*-amd64_*.deb 2>/dev/null | sort -V | tail -n1 || true)"
    [[ -n "$kdeb" ]] && kpkg="$(basename "$kdeb" | cut -d_ -f1)"
fi
[[ -n "$kpkg" ]] || kpkg="$(resolve_kernel_pkg)"
if [[ -z "$kpkg" ]]; then
    # No package list yet.
    if apt_update_once; then kpkg="$(resolve_kernel_pkg)"; fi
fi
[[ -n "$kpkg" ]] || nomirror "cannot resolve the kernel package (no apt package list)"
case "$kpkg" in
    linux-image-*-cloud-amd64) die "$kpkg is the cloud flavour: no CAN, no 9p; use the generic -amd64" ;;
    linux-image-*-amd64) ;;
    *) die "unexpected kernel package '$kpkg'" ;;
esac

for p in "$kpkg" "${user_pkgs[@]}"; do fetch "$p"; done
deb_files=()
for p in "$kpkg" "${user_pkgs[@]}"; do deb_files+=("$(cached_deb "$p")"); done

# Rebuild when a deb or the guest's own files change.
key="$( { for d in "${deb_files[@]}"; do basename "$d"; done
          sha256sum "$here/build-initramfs.sh" "$here/init" | cut -d' ' -f1
          printf '%s\n' "${modules[@]}"; } | sha256sum | cut -c1-16)"
out="$cache/build-$key"
if [[ $force == 0 && -f "$out/done" ]]; then
    echo "$out"
    exit 0
fi

log "building $out from: $(for d in "${deb_files[@]}"; do basename "$d"; done | tr '\n' ' ')"
rm -rf "$out"
mkdir -p "$out"
work="$(mktemp -d "$cache/tmp.XXXXXX")"
trap 'rm -rf "$work"' EXIT
pkgroot="$work/pkg"
rootfs="$work/rootfs"
mkdir -p "$pkgroot" "$rootfs"
for d in "${deb_files[@]}"; do dpkg-deb -x "$d" "$pkgroot"; done

kver="$(ls -1 "$pkgroot/lib/modules" | head -n1)"
[[ -n "$kver" && -f "$pkgroot/boot/vmlinuz-$kver" ]] || die "no kernel image in $kpkg"

# vmlinux: the bzImage's compressed payload, located via the boot protocol
# header (setup_sects at 0x1f1, payload_offset/length at 0x248/0x24c).
bz="$pkgroot/boot/vmlinuz-$kver"
rd_u8()  { od -An -tu1 -j "$1" -N1 "$bz" | tr -d ' '; }
rd_u32() { od -An -tu4 -j "$1" -N4 "$bz" | tr -d ' '; }
setup_sects="$(rd_u8 $((0x1f1)))"
payload_off="$(rd_u32 $((0x248)))"
payload_len="$(rd_u32 $((0x24c)))"
start=$(( (setup_sects + 1) * 512 + payload_off ))
grep -q '^CONFIG_KERNEL_XZ=y' "$pkgroot/boot/config-$kver" || die "kernel payload is not XZ"
grep -q '^CONFIG_PVH=y' "$pkgroot/boot/config-$kver" || die "kernel lacks CONFIG_PVH: vmlinux cannot boot directly"
dd if="$bz" bs=64K iflag=skip_bytes,count_bytes skip="$start" count="$payload_len" status=none | xz -dc --single-stream > "$out/vmlinux" \
    || die "cannot decompress the kernel payload"
[[ "$(head -c4 "$out/vmlinux" | od -An -c | tr -d ' ')" == '177ELF' ]] || die "extracted vmlinux is not ELF"

# The package ships no modules.dep; the extracted kmod (run on the host)
# computes the closure of the modules we need.
kmod_host="$work/kmodbin"
mkdir -p "$kmod_host"
for n in depmod modprobe; do ln -s "$pkgroot/bin/kmod" "$kmod_host/$n"; done
"$kmod_host/depmod" -b "$pkgroot" "$kver" || die "depmod on the package failed"
mods="$(for m in "${modules[@]}"; do
          "$kmod_host/modprobe" -d "$pkgroot" -S "$kver" --show-depends "$m" \
            || die "module $m missing from $kpkg"
        done | awk '$1 == "insmod" {print $2}' | sort -u)"
[[ -n "$mods" ]] || die "empty module closure"
mdir="lib/modules/$kver"
mkdir -p "$rootfs/$mdir"
cp "$pkgroot/$mdir"/modules.builtin "$pkgroot/$mdir"/modules.builtin.modinfo \
   "$pkgroot/$mdir"/modules.order "$rootfs/$mdir/"
while read -r ko; do
    rel="${ko#"$pkgroot"/}"
    mkdir -p "$rootfs/$(dirname "$rel")"
    cp "$ko" "$rootfs/$rel"
done <<< "$mods"
"$kmod_host/depmod" -b "$rootfs" "$kver" || die "depmod on the initramfs failed"

# busybox: one symlink per applet, except 'busybox' itself (a symlink named
# busybox pointing at busybox would replace the binary) and the module tools
# (kmod provides those).
mkdir -p "$rootfs"/{bin,sbin,usr/bin,usr/sbin,lib/x86_64-linux-gnu,lib64,etc,proc,sys,dev,tmp,run,root,mnt/share}
cp "$pkgroot/bin/busybox" "$rootfs/bin/busybox"
for a in $("$rootfs/bin/busybox" --list); do
    case "$a" in
        busybox|modprobe|insmod|rmmod|lsmod|depmod|modinfo) continue ;;
    esac
    ln -s busybox "$rootfs/bin/$a"
done
cp "$pkgroot/bin/kmod" "$rootfs/bin/kmod"
for n in modprobe insmod rmmod lsmod depmod modinfo; do ln -s ../bin/kmod "$rootfs/sbin/$n"; done

# can-utils, and the shared libraries ldd names for every dynamic binary.
cp "$pkgroot"/usr/bin/* "$rootfs/usr/bin/"
for b in "$rootfs/bin/kmod" "$rootfs"/usr/bin/*; do
    ldd "$b" 2>/dev/null | grep -q 'not a dynamic' && continue
    if ldd "$b" | grep -q 'not found'; then die "$(basename "$b"): $(ldd "$b" | grep 'not found')"; fi
    ldd "$b" | awk '/=>/ {print $3} /^[[:space:]]*\/lib/ {print $1}'
done | sort -u | while read -r lib; do
    [[ -n "$lib" ]] || continue
    case "$lib" in
        */ld-linux-x86-64.so.2) cp -L "$lib" "$rootfs/lib64/ld-linux-x86-64.so.2" ;;
        *) cp -L "$lib" "$rootfs/lib/x86_64-linux-gnu/" ;;
    esac
done
[[ -f "$rootfs/lib64/ld-linux-x86-64.so.2" ]] || die "dynamic loader not found via ldd"

# iceoryx2 needs users and groups to exist.
printf 'root:x:0:0:root:/root:/bin/sh\nnobody:x:65534:65534:nobody:/nonexistent:/bin/false\n' > "$rootfs/etc/passwd"
printf 'root:x:0:\nnogroup:x:65534:\n' > "$rootfs/etc/group"
echo "$kver" > "$rootfs/etc/uhp-vm-kver"
install -m 0755 "$here/init" "$rootfs/init"

# Uncompressed newc archive, written by the package's own busybox so the
# host needs no cpio; -R 0:0 makes it independent of who builds it.
(cd "$rootfs" && find . -mindepth 1 | LC_ALL=C sort \
    | "$rootfs/bin/busybox" cpio -o -H newc -R 0:0 > "$out/initramfs.cpio" 2>/dev/null) \
    || die "cpio failed"
echo "$kver" > "$out/kver"
echo "$kpkg" > "$out/kernel-package"
touch "$out/done"
for old in "$cache"/build-*; do [[ "$old" == "$out" ]] || rm -rf "$old"; done
log "done: $(du -h "$out/vmlinux" | cut -f1) vmlinux, $(du -h "$out/initramfs.cpio" | cut -f1) initramfs, kernel $kver"
echo "$out"
