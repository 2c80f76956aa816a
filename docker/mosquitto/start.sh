#!/bin/sh
# Build the password file from the UAVs' generated passwords (mosquitto_passwd
# hashes them; see docker/credentials.sh), copy the ACL beside it with private
# permissions, and run the broker. Runs as the image's mosquitto user.
set -eu
data=/mosquitto/data
pw="$data/passwd"
umask 077
: > "$pw"
for user in uav1 uav2 uav3; do
  mosquitto_passwd -b "$pw" "$user" "$(head -n 1 "/credentials/${user}/password")"
done
cp /mosquitto/config/acl "$data/acl"
chmod 0600 "$pw" "$data/acl"
exec mosquitto -c /mosquitto/config/mosquitto.conf
