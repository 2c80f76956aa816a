#!/bin/sh
# First start: a random broker password for each UAV, kept across restarts.
#
#   credentials.sh DIR USER...
#
# For each USER, DIR/USER/password is written once (24 random bytes, URL-safe
# base64) and never overwritten: the compose file mounts one named volume per
# UAV at DIR/USER, so a companion sees its own password only and the broker
# (which mounts them all, read-only) builds its password file from them.
# Passwords are made by Python's `secrets` (the image's own interpreter).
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
