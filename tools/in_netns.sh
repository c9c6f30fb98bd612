#!/usr/bin/env bash
# Run a command inside a fresh, loopback-only network namespace, so ROS 2 / DDS discovery in
# tests can neither see nor disturb anything on the host network.
#
#   tools/in_netns.sh CMD [ARGS...]
#
# Inside: `lo` is up with multicast on and 224.0.0.0/4 routed to it (DDS discovery uses
# multicast). Needs root, or unprivileged user namespaces (then `unshare --map-root-user`).
# If no namespace can be made this FAILS: it never falls back to the host network.
set -euo pipefail

die() { echo "in_netns.sh: ERROR: $*" >&2; exit 70; }

if [[ $# -eq 0 ]]; then
  echo "usage: $0 CMD [ARGS...]" >&2
  exit 64
fi

if [[ "${_GTMBMF_IN_NETNS:-}" != "1" ]]; then
  command -v unshare >/dev/null 2>&1 || die "'unshare' (util-linux) not found; cannot isolate the network"
  command -v ip >/dev/null 2>&1 || die "'ip' (iproute2) not found; cannot configure the namespace"
  self="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/$(basename "${BASH_SOURCE[0]}")"
  export _GTMBMF_IN_NETNS=1
  # probe first, so a refusal ends in the message below rather than in unshare's own
  if unshare --net -- true 2>/dev/null; then
    exec unshare --net -- "$self" "$@"
  fi
  # unprivileged: try a user namespace (gives CAP_NET_ADMIN inside the new netns)
  if unshare --net --map-root-user -- true 2>/dev/null; then
    exec unshare --net --map-root-user -- "$self" "$@"
  fi
  die "cannot create a network namespace (unshare --net is not permitted here: needs root,
  CAP_SYS_ADMIN or unprivileged user namespaces). Refusing to run the tests on the host
  network. In a container, run it with --cap-add SYS_ADMIN (or --privileged), or enable
  user namespaces (sysctl kernel.unprivileged_userns_clone=1)."
fi

# ---- inside the namespace ----
unset _GTMBMF_IN_NETNS
ip link set lo up || die "cannot bring up lo in the namespace"
ip link set lo multicast on || die "cannot enable multicast on lo"
ip route add 224.0.0.0/4 dev lo 2>/dev/null || ip route replace 224.0.0.0/4 dev lo \
  || die "cannot route multicast (224.0.0.0/4) to lo"

# sanity: nothing but lo may exist here
if ip -o link show | grep -v ': lo:' | grep -q .; then
  die "network namespace has interfaces besides lo: $(ip -o link show | cut -d: -f2 | tr '\n' ' ')"
fi

exec "$@"
