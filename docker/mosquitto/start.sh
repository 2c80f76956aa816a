#!/bin/sh
# Build the password file from the compose secrets (mosquitto_passwd hashes them),
# copy the ACL beside it with private permissions, and run the broker.
set -eu
data=/mosquitto/data
pw="$data/passwd"
: > "$pw"
for user in uav1 uav2 uav3; do
  mosquitto_passwd -b "$pw" "$user" "$(head -n 1 "/run/secrets/${user}_password")"
done
cp /mosquitto/config/acl "$data/acl"
chown mosquitto:mosquitto "$pw" "$data/acl"
chmod 0600 "$pw" "$data/acl"
exec mosquitto -c /mosquitto/config/mosquitto.conf
