#!/bin/sh
# First start: a random broker password for each UAV, and the MAVLink 2 signing
# passphrase, kept across restarts.
#
#   credentials.sh DIR NAME...
#
# For each NAME (a UAV id, or "signing" for the signing passphrase the emulator
# and the companions share), DIR/NAME/password is written once (24 random bytes,
# URL-safe base64) and never overwritten: the compose file mounts one named
# volume per name at DIR/NAME, so a companion sees its own broker password only
# (and the signing passphrase), and the broker (which mounts the UAVs', read-only)
# builds its password file from them. Made by Python's `secrets` (the image's own
# interpreter).
set -eu
dir=$1
shift
umask 022
for user in "$@"; do
  case $user in
    *[!A-Za-z0-9_-]*|'') echo "credentials: bad user name '$user'" >&2; exit 2 ;;
  esac
  mkdir -p "$dir/$user"
  pw="$dir/$user/password"
  if [ -s "$pw" ]; then
    echo "credentials: $user: kept"
    continue
  fi
  python3 -c 'import secrets; print(secrets.token_urlsafe(24))' > "$pw.tmp"
  mv "$pw.tmp" "$pw"
  echo "credentials: $user: generated"
done
